(* F_ListScanAdd: the one pass over a list that an ADD needs. Returns the slot of a pending
   target with this Id, -1 when there is none (the pass stops at that slot: the ADD is decided by
   it, Conflict and FreeSlot are then not complete). Else it gives whether a shot on Lane at
   FireUs (occupying OccupancyUs) would overlap the busy window of another pending target of the
   lane (Conflict, as F_ListConflict) and the first free slot (FreeSlot, -1 when the list is
   full). One pass instead of three (id, conflicts, free slot). O(capacity). *)
FUNCTION F_ListScanAdd : INT
VAR_IN_OUT
    Lists : T_Lists;
END_VAR
VAR_INPUT
    ListIndex : INT;        (* 0 front, 1 rear, 2 spray *)
    Id : UDINT;
    Capacity : INT;         (* ListCapacity *)
    Lane : INT;
    FireUs : LINT;
    OccupancyUs : LINT;     (* busy window of the new shot *)
    IsSpray : BOOL;
    CylExtendUs : LINT;
    CylRetractUs : LINT;
    NozzleMinOffUs : LINT;
END_VAR
VAR_OUTPUT
    Conflict : BOOL;        (* overlaps another pending target of the lane *)
    FreeSlot : INT;         (* first free slot, -1 when the list is full *)
END_VAR
VAR
    i : INT;
    OtherOccUs : LINT;
    Full : BOOL;
END_VAR
F_ListScanAdd := -1;
Conflict := FALSE;
FreeSlot := -1;
Full := Lists[ListIndex].PendingCount >= Capacity;
FOR i := 0 TO Capacity - 1 DO
    IF Lists[ListIndex].Slot[i].State = TS_PENDING THEN
        IF Lists[ListIndex].Slot[i].Id = Id THEN
            F_ListScanAdd := i;
            EXIT;
        END_IF;
        IF NOT Conflict AND Lists[ListIndex].Slot[i].Lane = Lane THEN
            OtherOccUs := F_OccupancyUs(IsSpray := IsSpray, DurationMs := Lists[ListIndex].Slot[i].DurationMs,
                CylExtendUs := CylExtendUs, CylRetractUs := CylRetractUs, NozzleMinOffUs := NozzleMinOffUs);
            Conflict := FireUs < Lists[ListIndex].Slot[i].FireUs + OtherOccUs AND Lists[ListIndex].Slot[i].FireUs < FireUs + OccupancyUs;
        END_IF;
    ELSIF FreeSlot < 0 AND NOT Full AND Lists[ListIndex].Slot[i].State = TS_FREE THEN
        FreeSlot := i;
    END_IF;
END_FOR;
END_FUNCTION
