"""The emulator's MAVLink side: pymavlink used as a codec over our own asyncio UDP transport.

Modules: frames (ENU <-> NED, geodetic), telemetry (message builders from a VehicleSnapshot and
the interval scheduler), setpoints (SET_POSITION_TARGET_LOCAL_NED decoding), commands
(COMMAND_LONG/INT and SET_MODE), params (PARAM_* protocol), signing (MAVLink 2 signing policy),
transport (UDP + per-peer parsers), endpoint (one vehicle on its socket).
"""
