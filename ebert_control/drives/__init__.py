"""CiA 402 drive layer: power state machine, PDO codec, CANopen and EtherCAT transports, emulator."""
