(* E_TargetOutcome: how a target left its list, as the outcome ring reports it (OutcomeRing
   entries; codes by F_TargetOutcomeCode). 0 NONE, 1 FIRED, 2 MISSED, 3 CLEARED.
   A CANCEL is not an outcome: the mailbox answers it (TR_CANCELLED). *)
TYPE
    E_TargetOutcome : (
        OC_NONE,        (* entry never written *)
        OC_FIRED,       (* its shot started (F_ListFire), at the recorded time *)
        OC_MISSED,      (* due but not fired within FireToleranceUs (not AUTO, actuator busy, scan overrun): never fired *)
        OC_CLEARED      (* removed when the PLC went SAFE (F_ListClear): never fired *)
    );
END_TYPE
