(* ST_TargetList: one target list (front stamp rank, rear stamp rank or sprayers) with its ring of
   recent ids and its counters. Array bounds are ListCapacity - 1 and RecentIdCount - 1 of the
   parameter list (CONFIGURATION WeedControl); plc/tests/test_params.py fails if they disagree. *)
TYPE
    ST_TargetList : STRUCT
        Slot : ARRAY[0..63] OF ST_Target;   (* ListCapacity slots *)
        Recent : ARRAY[0..127] OF UDINT;    (* RecentIdCount ids that fired, were missed or cancelled *)
        RecentNext : INT := 0;              (* next ring position to overwrite *)
        RecentMaxId : UDINT := 0;           (* largest id ever put into Recent: a larger id cannot be there, so the ring is not searched for it (the gateway's ids grow) *)
        PendingCount : INT := 0;            (* slots in TS_PENDING *)
        NextFireUs : LINT := 9223372036854775807; (* smallest FireUs of a pending slot, LINT max when empty *)
        Accepted : DINT := 0;               (* counters, see ListCounters *)
        Updated : DINT := 0;
        Cancelled : DINT := 0;
        Fired : DINT := 0;
        Missed : DINT := 0;
        Late : DINT := 0;
        Rejected : DINT := 0;               (* DUPLICATE, FULL, INVALID, BUSY, NOT_AUTO *)
        LastFiredId : UDINT := 0;           (* id of the last target fired *)
        LastFiredUs : LINT := 0;            (* PLC clock of the scan that fired it *)
        LastFiredDelayUs : LINT := 0;       (* actual firing time minus (fire time - lead) *)
    END_STRUCT;
END_TYPE
