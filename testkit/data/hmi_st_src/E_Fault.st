(* Test copy of the shape of the PLC's fault enumeration (hmi tests only). *)
TYPE E_Fault : (
    FaultNone := 0,
    FaultWatchdog := 1,     (* gateway heartbeat stopped *)
    FaultClockSync := 2,    (* clock sync reported bad in AUTO *)
    FaultEStop := 3
) END_TYPE
