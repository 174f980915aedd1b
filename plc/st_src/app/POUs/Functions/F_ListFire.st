(* F_ListFire: fires the due targets of one list on its bank of actuators; call once per scan
   after F_ActuatorStep. A pending target is due in the first scan with NowUs >= FireUs - LeadUs.
   A due target that could not fire in time is MISSED (counted, removed, never fired) as soon as
   NowUs > FireUs - LeadUs + ToleranceUs; before that it fires when Enabled (AUTO) and its actuator
   is READY: the shot starts now, the actual firing time and delay are recorded, the id is
   remembered. Either way the target's outcome (FIRED or MISSED, this scan's clock) goes into the
   outcome ring (F_OutcomeAppend).
   Returns the number of targets fired in this scan. Costs nothing while nothing is due
   (Lists[ListIndex].NextFireUs), one pass over the list otherwise. *)
FUNCTION F_ListFire : INT
VAR_IN_OUT
    Lists : T_Lists;
    Banks : T_Banks;     (* Banks[ListIndex]: the actuators of that list *)
    Outcomes : T_OutcomeRing;   (* OutcomeRing *)
    OutcomeLog : ST_OutcomeLog;
END_VAR
VAR_INPUT
    ListIndex : INT;    (* 0 front, 1 rear, 2 spray *)
    NowUs : LINT;
    LeadUs : LINT;
    ToleranceUs : LINT;     (* FireToleranceUs *)
    Enabled : BOOL;         (* TRUE in AUTO *)
    IsSpray : BOOL;
    CylExtendUs : LINT;
    CylRetractUs : LINT;
    NozzleMinOffUs : LINT;
    Capacity : INT;         (* ListCapacity *)
    RingSize : INT;         (* RecentIdCount *)
    OutcomeSize : INT;      (* OutcomeRingSize *)
    OutcomeHeaderWords : INT;
    OutcomeEntryWords : INT;
END_VAR
VAR
    i : INT;
    Lane : INT;
    Fired : INT;
    TriggerUs : LINT;
    OnUs : LINT;
    RecoverUs : LINT;
    Started : BOOL;
    Removed : BOOL;
    Count : UDINT;
    Best : LINT;            (* smallest FireUs still pending *)
END_VAR
Fired := 0;
Best := 9223372036854775807;
IF Lists[ListIndex].PendingCount > 0 AND NowUs >= Lists[ListIndex].NextFireUs - LeadUs THEN
    FOR i := 0 TO Capacity - 1 DO
        IF Lists[ListIndex].Slot[i].State = TS_PENDING THEN
            TriggerUs := Lists[ListIndex].Slot[i].FireUs - LeadUs;
            IF NowUs >= TriggerUs THEN
                Lane := Lists[ListIndex].Slot[i].Lane;
                Started := FALSE;
                IF NowUs > TriggerUs + ToleranceUs THEN
                    (* too late to fire: never fired late *)
                    Lists[ListIndex].Missed := Lists[ListIndex].Missed + 1;
                    Count := F_OutcomeAppend(Ring := Outcomes, State := OutcomeLog, Outcome := OC_MISSED,
                        ListIndex := ListIndex, Id := Lists[ListIndex].Slot[i].Id, EventUs := NowUs,
                        RingSize := OutcomeSize, HeaderWords := OutcomeHeaderWords,
                        EntryWords := OutcomeEntryWords);
                    Removed := F_ListRemove(Lists := Lists, ListIndex := ListIndex, SlotIndex := i, RingSize := RingSize);
                ELSIF Enabled THEN
                    IF IsSpray THEN
                        OnUs := INT_TO_LINT(Lists[ListIndex].Slot[i].DurationMs) * 1000;
                        RecoverUs := NozzleMinOffUs;
                    ELSE
                        OnUs := CylExtendUs;
                        RecoverUs := CylRetractUs;
                    END_IF;
                    Started := F_ActuatorStart(Banks := Banks, BankIndex := ListIndex, Lane := Lane, NowUs := NowUs, OnUs := OnUs,
                        RecoverUs := RecoverUs);
                END_IF;
                IF Started THEN
                    Lists[ListIndex].Fired := Lists[ListIndex].Fired + 1;
                    Lists[ListIndex].LastFiredId := Lists[ListIndex].Slot[i].Id;
                    Lists[ListIndex].LastFiredUs := NowUs;
                    Lists[ListIndex].LastFiredDelayUs := NowUs - TriggerUs;
                    Count := F_OutcomeAppend(Ring := Outcomes, State := OutcomeLog, Outcome := OC_FIRED,
                        ListIndex := ListIndex, Id := Lists[ListIndex].Slot[i].Id, EventUs := NowUs,
                        RingSize := OutcomeSize, HeaderWords := OutcomeHeaderWords,
                        EntryWords := OutcomeEntryWords);
                    Removed := F_ListRemove(Lists := Lists, ListIndex := ListIndex, SlotIndex := i, RingSize := RingSize);
                    Fired := Fired + 1;
                END_IF;
            END_IF;
        END_IF;
        (* the next due of what stays pending, in the same pass (= F_ListNextFire afterwards) *)
        IF Lists[ListIndex].Slot[i].State = TS_PENDING AND Lists[ListIndex].Slot[i].FireUs < Best THEN
            Best := Lists[ListIndex].Slot[i].FireUs;
        END_IF;
    END_FOR;
    Lists[ListIndex].NextFireUs := Best;
END_IF;
F_ListFire := Fired;
END_FUNCTION
