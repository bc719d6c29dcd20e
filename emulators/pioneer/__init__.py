"""The Pioneer 3-DX / PeopleBot base: behaviour (motion, sonar, odometry) without bytes.

:mod:`emulators.pioneer_sip` is its ARCOS interface: it turns packets into calls on
:class:`emulators.pioneer.robot.PioneerRobot` and the robot's state into SIPs.
"""
