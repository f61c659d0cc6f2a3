"""Wire formats and ports: NMEA reader, firmware link codec, serial ports."""
