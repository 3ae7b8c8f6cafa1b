"""The emulator's vehicle profiles and vehicle sets; installed as package data
(`sitl.vehicle_configs`), so an installed nsf-sitl finds a set by name (`nsf-sitl 3quad`)."""
