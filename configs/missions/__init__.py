"""The mission files shipped with nsf_gcs; installed as package data (`nsf_gcs.missions`), so an
installed nsf-gcs finds them by name (`nsf-gcs run table1_3uav --sitl`)."""
