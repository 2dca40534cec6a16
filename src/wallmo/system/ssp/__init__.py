"""The SSP file format: reading, writing and checking WallMo's SSP."""
