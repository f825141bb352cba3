"""Training and comparison of learned agents on ``UnderactuatedPointing-v0``."""
