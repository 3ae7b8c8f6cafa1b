"""The campaign files shipped with nsf_gcs; installed as package data (`nsf_gcs.campaigns`), so an
installed nsf-gcs finds them by name (`nsf-gcs campaign small_example --out runs/small`)."""
