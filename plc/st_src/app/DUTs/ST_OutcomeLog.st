(* ST_OutcomeLog: the PLC's own state of the outcome ring (the published ring is written from it,
   never read back, so a stray register write cannot corrupt the count). *)
TYPE
    ST_OutcomeLog : STRUCT
        Total : UDINT := 0;     (* outcomes since start (wraps at 2^32 to 0) *)
        Next : INT := 0;        (* entry written next: the oldest entry once the ring is full *)
    END_STRUCT;
END_TYPE
