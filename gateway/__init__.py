"""The gateway: Zenoh targets into the PLC's mailbox over Modbus TCP/RTU, fates and status out.

>>> from gateway.core import Gateway
>>> from gateway.config import GatewayConfig
>>> from gateway.messages import TargetMessage

The package has no exports of its own: import from its modules, so that a process that needs
only the message schema (the sidecar, the HMI) does not load the gateway's IO loops. The PLC link
and register map it drives are :mod:`plclink` (shared with :mod:`clocksync`).
"""
