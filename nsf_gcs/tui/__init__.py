"""The operator console (Textual): `nsf-gcs console`. Nothing headless imports this package."""
