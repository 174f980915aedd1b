(* F_TargetOutcomeCode: register value of an outcome (OutcomeRing entries), see E_TargetOutcome.
   Portable mapping (MatIEC has no enumeration-to-integer conversion). *)
FUNCTION F_TargetOutcomeCode : WORD
VAR_INPUT
    Value : E_TargetOutcome;
END_VAR
CASE Value OF
    OC_FIRED: F_TargetOutcomeCode := 1;
    OC_MISSED: F_TargetOutcomeCode := 2;
    OC_CLEARED: F_TargetOutcomeCode := 3;
ELSE
    F_TargetOutcomeCode := 0;
END_CASE;
END_FUNCTION
