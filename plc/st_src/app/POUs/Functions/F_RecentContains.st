(* F_RecentContains: TRUE when the id is in the list's ring of recent ids (fired, missed or
   cancelled), so that a retry never gives a second shot. O(RingSize); O(1) for an id larger
   than every id the ring ever took (RecentMaxId): a new target of the gateway, whose ids grow. *)
FUNCTION F_RecentContains : BOOL
VAR_IN_OUT
    Lists : T_Lists;
END_VAR
VAR_INPUT
    ListIndex : INT;    (* 0 front, 1 rear, 2 spray *)
    Id : UDINT;
    RingSize : INT;     (* RecentIdCount *)
END_VAR
VAR
    i : INT;
END_VAR
F_RecentContains := FALSE;
IF Id > Lists[ListIndex].RecentMaxId THEN
    RETURN;
END_IF;
FOR i := 0 TO RingSize - 1 DO
    IF Lists[ListIndex].Recent[i] = Id THEN
        F_RecentContains := TRUE;
        EXIT;
    END_IF;
END_FOR;
END_FUNCTION
