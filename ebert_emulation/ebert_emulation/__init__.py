"""eBert's test bench: what stands in for the hardware and what drives experiments on it.

Depends on ebert_control (the product); ebert_control reaches what it needs from here only
through entry points (the `loopback` transport, the link-side plants, the emulated EtherCAT
segment).
"""
