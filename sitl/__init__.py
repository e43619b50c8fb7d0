"""A kinematic ArduSub-like MAVLink vehicle for tests, demos and rehearsals."""
