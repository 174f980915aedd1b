(* F_ListRemove: frees a pending slot and remembers its id in the ring of recent ids (the oldest
   entry is overwritten). Returns FALSE when the slot was not pending. NextFireUs is left to the
   caller (F_ListNextFire). *)
FUNCTION F_ListRemove : BOOL
VAR_IN_OUT
    Lists : T_Lists;
END_VAR
VAR_INPUT
    ListIndex : INT;    (* 0 front, 1 rear, 2 spray *)
    SlotIndex : INT;
    RingSize : INT;     (* RecentIdCount *)
END_VAR
F_ListRemove := FALSE;
IF Lists[ListIndex].Slot[SlotIndex].State = TS_PENDING THEN
    Lists[ListIndex].Recent[Lists[ListIndex].RecentNext] := Lists[ListIndex].Slot[SlotIndex].Id;
    IF Lists[ListIndex].Slot[SlotIndex].Id > Lists[ListIndex].RecentMaxId THEN
        Lists[ListIndex].RecentMaxId := Lists[ListIndex].Slot[SlotIndex].Id;
    END_IF;
    Lists[ListIndex].RecentNext := Lists[ListIndex].RecentNext + 1;
    IF Lists[ListIndex].RecentNext >= RingSize THEN
        Lists[ListIndex].RecentNext := 0;
    END_IF;
    Lists[ListIndex].Slot[SlotIndex].State := TS_FREE;
    Lists[ListIndex].PendingCount := Lists[ListIndex].PendingCount - 1;
    F_ListRemove := TRUE;
END_IF;
END_FUNCTION
