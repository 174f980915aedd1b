(* F_ListClear: removes every pending target (SAFE). Each one is counted as missed, its id is
   remembered, so a retry after recovery cannot fire it, and its outcome CLEARED (NowUs) goes into
   the outcome ring (F_OutcomeAppend). Returns the number removed. *)
FUNCTION F_ListClear : INT
VAR_IN_OUT
    Lists : T_Lists;
    Outcomes : T_OutcomeRing;   (* OutcomeRing *)
    OutcomeLog : ST_OutcomeLog;
END_VAR
VAR_INPUT
    ListIndex : INT;    (* 0 front, 1 rear, 2 spray *)
    NowUs : LINT;       (* PLC clock of this scan *)
    Capacity : INT;     (* ListCapacity *)
    RingSize : INT;     (* RecentIdCount *)
    OutcomeSize : INT;  (* OutcomeRingSize *)
    OutcomeHeaderWords : INT;
    OutcomeEntryWords : INT;
END_VAR
VAR
    i : INT;
    Removed : INT;
    Count : UDINT;
END_VAR
Removed := 0;
IF Lists[ListIndex].PendingCount > 0 THEN
    FOR i := 0 TO Capacity - 1 DO
        IF F_ListRemove(Lists := Lists, ListIndex := ListIndex, SlotIndex := i, RingSize := RingSize) THEN
            Removed := Removed + 1;
            Count := F_OutcomeAppend(Ring := Outcomes, State := OutcomeLog, Outcome := OC_CLEARED,
                ListIndex := ListIndex, Id := Lists[ListIndex].Slot[i].Id, EventUs := NowUs,
                RingSize := OutcomeSize, HeaderWords := OutcomeHeaderWords,
                EntryWords := OutcomeEntryWords);
        END_IF;
    END_FOR;
END_IF;
Lists[ListIndex].Missed := Lists[ListIndex].Missed + INT_TO_DINT(Removed);
Lists[ListIndex].NextFireUs := 9223372036854775807;
F_ListClear := Removed;
END_FUNCTION
