"""Emulated CiA 402 drives (CANopen and EtherCAT), the EtherCAT segment, loopback and pty CAN buses."""
