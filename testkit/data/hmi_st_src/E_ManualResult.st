(* Test copy of the shape of the PLC's manual-check result enumeration (hmi tests only). *)
TYPE E_ManualResult : (
    MrNone := 0,            (* no answer yet *)
    MrAccepted := 1,        (* pulse started *)
    MrNotManual := 2,       (* refused: PLC not in MANUAL *)
    MrMachineMoving := 3,   (* refused: vehicle not at standstill *)
    MrTargetPending,        // refused: targets pending in a list
    MrPulseOutOfBounds,     (* refused: pulse length outside the bounds of the PLC *)
    MrBadIndex := 7
) END_TYPE
