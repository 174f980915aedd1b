"""The PC's end of the PLC link, below both the gateway and clock sync.

- :mod:`plclink.link`: the Modbus master of one PLC (TCP, RTU or in process), one request at a
  time, typed errors (``PlcLink``, ``ModbusTarget``, ``LinkError``).
- :mod:`plclink.plcmap`: the PLC interface's register addresses, read from the ST declarations by
  the soft PLC's parser (``PlcMap``).
- :mod:`plclink.pc_clock`: the PC clock every exchange is stamped with (the running event loop's).
- :mod:`plclink.config`: what of the unit file these need (the Modbus endpoint, the PLC program's
  sources).

The package has no exports of its own: import from its modules (``from plclink.link import
PlcLink``), so that reading the clock does not load the Modbus client.
"""
