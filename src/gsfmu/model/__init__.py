"""The vehicle model: data, kinematics, rigid-body dynamics, actuators, trim and linearization."""
