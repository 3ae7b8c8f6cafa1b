"""sitl: an emulator of AR.Drone-like quadrotors and Pioneer-like rovers as PX4-like MAVLink
endpoints. It is an independent implementation and never imports nsf_gcs."""
