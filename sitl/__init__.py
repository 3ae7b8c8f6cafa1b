"""sitl: an emulator of AR.Drone-like quadrotors and Pioneer-like rovers as PX4-like MAVLink endpoints. It never imports nsf_gcs."""
