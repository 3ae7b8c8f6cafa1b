"""nsf_gcs: a MAVLink ground station for null-space formation control of three vehicles."""
