(* FB_TestTargetList: ADD / UPDATE / CANCEL results of F_ApplyRecord, firing by F_ListFire, and
   the outcome ring (F_OutcomeAppend) fed by firing, missing and clearing. *)
FUNCTION_BLOCK FB_TestTargetList
VAR
    Lists : T_Lists;
    FreshLists : T_Lists;
    Banks : T_Banks;
    FreshBanks : T_Banks;
    Ok : BOOL;
    Res : E_TargetResult;
    Fired : INT;
    i : INT;
    Fault : BOOL;
    Ring : T_OutcomeRing;
    FreshRing : T_OutcomeRing;
    RingState : ST_OutcomeLog;
    FreshRingState : ST_OutcomeLog;
    Count : UDINT;
    Removed : INT;
END_VAR
IF TEST('AddResults') THEN
    Lists := FreshLists; Banks := FreshBanks; Ring := FreshRing; RingState := FreshRingState;
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 7, FireUs := 500000, Lane := 3, DurationMs := 0, NowUs := 100000, LeadUs := 20000, IsSpray := FALSE);
    Ok := AssertTrue(Condition := Res = TR_ACCEPTED, Message := 'ADD accepted');
    Ok := AssertEquals_INT(Expected := 1, Actual := Lists[0].PendingCount, Message := 'one pending');
    Ok := AssertEquals_LINT(Expected := 500000, Actual := Lists[0].NextFireUs, Message := 'next fire time');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 7, FireUs := 500000, Lane := 3, DurationMs := 99, NowUs := 100000, LeadUs := 20000, IsSpray := FALSE);
    Ok := AssertTrue(Condition := Res = TR_DUPLICATE, Message := 'same id and content (duration ignored for cylinders) is DUPLICATE');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 7, FireUs := 600000, Lane := 3, DurationMs := 0, NowUs := 100000, LeadUs := 20000, IsSpray := FALSE);
    Ok := AssertTrue(Condition := Res = TR_INVALID, Message := 'pending id with other content is INVALID');
    Ok := AssertEquals_INT(Expected := 1, Actual := Lists[0].PendingCount, Message := 'still one pending');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 8, FireUs := 119999, Lane := 0, DurationMs := 0, NowUs := 100000, LeadUs := 20000, IsSpray := FALSE);
    Ok := AssertTrue(Condition := Res = TR_LATE, Message := 'fire - lead before now is LATE');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 9, FireUs := 120000, Lane := 0, DurationMs := 0, NowUs := 100000, LeadUs := 20000, IsSpray := FALSE);
    Ok := AssertTrue(Condition := Res = TR_ACCEPTED, Message := 'fire - lead = now accepted (fires this scan)');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 10, FireUs := 500000, Lane := 9, DurationMs := 0, NowUs := 100000, LeadUs := 0, IsSpray := FALSE);
    Ok := AssertTrue(Condition := Res = TR_INVALID, Message := 'lane 9 INVALID');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 0, FireUs := 500000, Lane := 1, DurationMs := 0, NowUs := 100000, LeadUs := 0, IsSpray := FALSE);
    Ok := AssertTrue(Condition := Res = TR_INVALID, Message := 'id 0 INVALID');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 11, FireUs := 500000, Lane := 1, DurationMs := 0, NowUs := 100000, LeadUs := 0, IsSpray := FALSE, IsAuto := FALSE);
    Ok := AssertTrue(Condition := Res = TR_NOT_AUTO, Message := 'not in AUTO');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 12, FireUs := 40000000, Lane := 1, DurationMs := 0, NowUs := 100000, LeadUs := 0, IsSpray := FALSE);
    Ok := AssertTrue(Condition := Res = TR_INVALID, Message := 'beyond the 30 s horizon');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 13, FireUs := 500000, Lane := 1, DurationMs := 0, NowUs := 100000, LeadUs := 0, IsSpray := TRUE);
    Ok := AssertTrue(Condition := Res = TR_INVALID, Message := 'spray duration 0 INVALID');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 13, FireUs := 500000, Lane := 1, DurationMs := 251, NowUs := 100000, LeadUs := 0, IsSpray := TRUE);
    Ok := AssertTrue(Condition := Res = TR_INVALID, Message := 'spray duration above SprayMaxMs INVALID');
    Ok := AssertEquals_DINT(Expected := 2, Actual := Lists[0].Accepted, Message := 'accepted counter');
    Ok := AssertEquals_DINT(Expected := 1, Actual := Lists[0].Late, Message := 'late counter');
    Ok := AssertEquals_DINT(Expected := 8, Actual := Lists[0].Rejected, Message := 'rejected counter');
    Ok := TEST_FINISHED();
END_IF;
IF TEST('BusyWindowAndFull') THEN
    Lists := FreshLists; Banks := FreshBanks; Ring := FreshRing; RingState := FreshRingState;
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 1, FireUs := 1000000, Lane := 4, DurationMs := 0, NowUs := 0, LeadUs := 0, IsSpray := FALSE);
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 2, FireUs := 1079999, Lane := 4, DurationMs := 0, NowUs := 0, LeadUs := 0, IsSpray := FALSE);
    Ok := AssertTrue(Condition := Res = TR_BUSY, Message := 'inside extend + retract after another shot: BUSY');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 2, FireUs := 920001, Lane := 4, DurationMs := 0, NowUs := 0, LeadUs := 0, IsSpray := FALSE);
    Ok := AssertTrue(Condition := Res = TR_BUSY, Message := 'its own window covers the other shot: BUSY');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 2, FireUs := 1080000, Lane := 4, DurationMs := 0, NowUs := 0, LeadUs := 0, IsSpray := FALSE);
    Ok := AssertTrue(Condition := Res = TR_ACCEPTED, Message := 'right after the window');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 3, FireUs := 1000000, Lane := 5, DurationMs := 0, NowUs := 0, LeadUs := 0, IsSpray := FALSE);
    Ok := AssertTrue(Condition := Res = TR_ACCEPTED, Message := 'other lane same time');
    Ok := F_ActuatorStart(Banks := Banks, BankIndex := 0, Lane := 6, NowUs := 0, OnUs := 40000, RecoverUs := 40000);
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 4, FireUs := 79999, Lane := 6, DurationMs := 0, NowUs := 0, LeadUs := 0, IsSpray := FALSE);
    Ok := AssertTrue(Condition := Res = TR_BUSY, Message := 'actuator busy with a running shot');
    Lists := FreshLists; Banks := FreshBanks; Ring := FreshRing; RingState := FreshRingState;
    FOR i := 0 TO 63 DO
        Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := INT_TO_UDINT(100 + i), FireUs := LINT#1000000 + LINT#100000 * INT_TO_LINT(i), Lane := 0, DurationMs := 0, NowUs := 0, LeadUs := 0, IsSpray := FALSE);
    END_FOR;
    Ok := AssertEquals_INT(Expected := 64, Actual := Lists[0].PendingCount, Message := 'list full');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 999, FireUs := 500000, Lane := 1, DurationMs := 0, NowUs := 0, LeadUs := 0, IsSpray := FALSE);
    Ok := AssertTrue(Condition := Res = TR_FULL, Message := 'FULL');
    Ok := AssertEquals_UDINT(Expected := 100, Actual := Lists[0].Slot[0].Id, Message := 'nothing overwritten');
    Ok := TEST_FINISHED();
END_IF;
IF TEST('UpdateCancel') THEN
    Lists := FreshLists; Banks := FreshBanks; Ring := FreshRing; RingState := FreshRingState;
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 21, FireUs := 500000, Lane := 2, DurationMs := 30, NowUs := 0, LeadUs := 0, IsSpray := TRUE);
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_UPDATE, Id := 21, FireUs := 400000, Lane := 3, DurationMs := 40, NowUs := 0, LeadUs := 0, IsSpray := TRUE);
    Ok := AssertTrue(Condition := Res = TR_UPDATED, Message := 'UPDATED');
    Ok := AssertEquals_LINT(Expected := 400000, Actual := Lists[0].NextFireUs, Message := 'new fire time');
    Ok := AssertEquals_INT(Expected := 3, Actual := Lists[0].Slot[F_ListFindId(Lists := Lists, ListIndex := 0, Id := 21, Capacity := 64)].Lane, Message := 'new lane');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_UPDATE, Id := 22, FireUs := 400000, Lane := 3, DurationMs := 40, NowUs := 0, LeadUs := 0, IsSpray := TRUE);
    Ok := AssertTrue(Condition := Res = TR_INVALID, Message := 'UPDATE of an unknown id');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_UPDATE, Id := 21, FireUs := 1000, Lane := 3, DurationMs := 40, NowUs := 2000, LeadUs := 0, IsSpray := TRUE);
    Ok := AssertTrue(Condition := Res = TR_LATE, Message := 'UPDATE to a past time is LATE');
    Ok := AssertEquals_LINT(Expected := 400000, Actual := Lists[0].NextFireUs, Message := 'rejected update leaves the target');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_CANCEL, Id := 21, FireUs := 0, Lane := 0, DurationMs := 0, NowUs := 0, LeadUs := 0, IsSpray := TRUE);
    Ok := AssertTrue(Condition := Res = TR_CANCELLED, Message := 'CANCELLED');
    Ok := AssertEquals_INT(Expected := 0, Actual := Lists[0].PendingCount, Message := 'removed');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_CANCEL, Id := 21, FireUs := 0, Lane := 0, DurationMs := 0, NowUs := 0, LeadUs := 0, IsSpray := TRUE);
    Ok := AssertTrue(Condition := Res = TR_DUPLICATE, Message := 'second cancel DUPLICATE');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 21, FireUs := 500000, Lane := 2, DurationMs := 30, NowUs := 0, LeadUs := 0, IsSpray := TRUE);
    Ok := AssertTrue(Condition := Res = TR_DUPLICATE, Message := 'a cancelled id never comes back');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_CANCEL, Id := 23, FireUs := 0, Lane := 0, DurationMs := 0, NowUs := 0, LeadUs := 0, IsSpray := TRUE);
    Ok := AssertTrue(Condition := Res = TR_INVALID, Message := 'cancel of an unknown id');
    Ok := AssertEquals_DINT(Expected := 1, Actual := Lists[0].Updated, Message := 'updated counter');
    Ok := AssertEquals_DINT(Expected := 1, Actual := Lists[0].Cancelled, Message := 'cancelled counter');
    Ok := TEST_FINISHED();
END_IF;
IF TEST('FireOnTimeAndMiss') THEN
    Lists := FreshLists; Banks := FreshBanks; Ring := FreshRing; RingState := FreshRingState;
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 31, FireUs := 100000, Lane := 0, DurationMs := 50, NowUs := 0, LeadUs := 10000, IsSpray := TRUE);
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 32, FireUs := 200000, Lane := 1, DurationMs := 50, NowUs := 0, LeadUs := 10000, IsSpray := TRUE);
    Fired := F_ListFire(Lists := Lists, Banks := Banks, Outcomes := Ring, OutcomeLog := RingState, ListIndex := 0, NowUs := 89999, LeadUs := 10000, ToleranceUs := 3000, Enabled := TRUE, IsSpray := TRUE, CylExtendUs := 0, CylRetractUs := 0, NozzleMinOffUs := 20000, Capacity := 64, RingSize := 128, OutcomeSize := 15, OutcomeHeaderWords := 3, OutcomeEntryWords := 8);
    Ok := AssertEquals_INT(Expected := 0, Actual := Fired, Message := 'not before fire - lead');
    Fired := F_ListFire(Lists := Lists, Banks := Banks, Outcomes := Ring, OutcomeLog := RingState, ListIndex := 0, NowUs := 90000, LeadUs := 10000, ToleranceUs := 3000, Enabled := TRUE, IsSpray := TRUE, CylExtendUs := 0, CylRetractUs := 0, NozzleMinOffUs := 20000, Capacity := 64, RingSize := 128, OutcomeSize := 15, OutcomeHeaderWords := 3, OutcomeEntryWords := 8);
    Ok := AssertEquals_INT(Expected := 1, Actual := Fired, Message := 'fires at fire - lead');
    Ok := AssertTrue(Condition := Banks[0].Act[0].ValveOn, Message := 'nozzle 0 on');
    Ok := AssertEquals_LINT(Expected := 140000, Actual := Banks[0].Act[0].PhaseEndUs, Message := 'on for the target duration');
    Ok := AssertEquals_UDINT(Expected := 31, Actual := Lists[0].LastFiredId, Message := 'last fired id');
    Ok := AssertEquals_LINT(Expected := 90000, Actual := Lists[0].LastFiredUs, Message := 'actual firing time');
    Ok := AssertEquals_LINT(Expected := 200000, Actual := Lists[0].NextFireUs, Message := 'next is id 32');
    Fired := F_ListFire(Lists := Lists, Banks := Banks, Outcomes := Ring, OutcomeLog := RingState, ListIndex := 0, NowUs := 90500, LeadUs := 10000, ToleranceUs := 3000, Enabled := TRUE, IsSpray := TRUE, CylExtendUs := 0, CylRetractUs := 0, NozzleMinOffUs := 20000, Capacity := 64, RingSize := 128, OutcomeSize := 15, OutcomeHeaderWords := 3, OutcomeEntryWords := 8);
    Ok := AssertEquals_INT(Expected := 0, Actual := Fired, Message := 'fired once only');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 31, FireUs := 100000, Lane := 0, DurationMs := 50, NowUs := 0, LeadUs := 10000, IsSpray := TRUE);
    Ok := AssertTrue(Condition := Res = TR_DUPLICATE, Message := 'a fired id is DUPLICATE');
    (* id 32 due at 190000 but disabled (not AUTO): MISSED after the tolerance, never fired *)
    Fired := F_ListFire(Lists := Lists, Banks := Banks, Outcomes := Ring, OutcomeLog := RingState, ListIndex := 0, NowUs := 190000, LeadUs := 10000, ToleranceUs := 3000, Enabled := FALSE, IsSpray := TRUE, CylExtendUs := 0, CylRetractUs := 0, NozzleMinOffUs := 20000, Capacity := 64, RingSize := 128, OutcomeSize := 15, OutcomeHeaderWords := 3, OutcomeEntryWords := 8);
    Fired := F_ListFire(Lists := Lists, Banks := Banks, Outcomes := Ring, OutcomeLog := RingState, ListIndex := 0, NowUs := 193000, LeadUs := 10000, ToleranceUs := 3000, Enabled := FALSE, IsSpray := TRUE, CylExtendUs := 0, CylRetractUs := 0, NozzleMinOffUs := 20000, Capacity := 64, RingSize := 128, OutcomeSize := 15, OutcomeHeaderWords := 3, OutcomeEntryWords := 8);
    Ok := AssertEquals_INT(Expected := 1, Actual := Lists[0].PendingCount, Message := 'kept within the tolerance');
    Fired := F_ListFire(Lists := Lists, Banks := Banks, Outcomes := Ring, OutcomeLog := RingState, ListIndex := 0, NowUs := 193001, LeadUs := 10000, ToleranceUs := 3000, Enabled := TRUE, IsSpray := TRUE, CylExtendUs := 0, CylRetractUs := 0, NozzleMinOffUs := 20000, Capacity := 64, RingSize := 128, OutcomeSize := 15, OutcomeHeaderWords := 3, OutcomeEntryWords := 8);
    Ok := AssertEquals_INT(Expected := 0, Actual := Lists[0].PendingCount, Message := 'dropped after the tolerance');
    Ok := AssertEquals_INT(Expected := 0, Actual := Fired, Message := 'never fired late');
    Ok := AssertEquals_DINT(Expected := 1, Actual := Lists[0].Missed, Message := 'missed counter');
    Ok := AssertEquals_DINT(Expected := 1, Actual := Lists[0].Fired, Message := 'fired counter');
    Ok := TEST_FINISHED();
END_IF;
IF TEST('BusyActuatorWithinTolerance') THEN
    Lists := FreshLists; Banks := FreshBanks; Ring := FreshRing; RingState := FreshRingState;
    Ok := F_ActuatorStart(Banks := Banks, BankIndex := 0, Lane := 2, NowUs := 0, OnUs := 40000, RecoverUs := 40000);
    Lists[0].Slot[0].Id := 41; Lists[0].Slot[0].FireUs := 79000; Lists[0].Slot[0].Lane := 2; Lists[0].Slot[0].State := TS_PENDING;
    Lists[0].PendingCount := 1; Lists[0].NextFireUs := 79000;
    Fault := F_ActuatorStep(Banks := Banks, BankIndex := 0, Lane := 2, NowUs := 40000, Retracted := FALSE, SensorTimeoutUs := 250000);
    Fault := F_ActuatorStep(Banks := Banks, BankIndex := 0, Lane := 2, NowUs := 79000, Retracted := FALSE, SensorTimeoutUs := 250000);
    Fired := F_ListFire(Lists := Lists, Banks := Banks, Outcomes := Ring, OutcomeLog := RingState, ListIndex := 0, NowUs := 79000, LeadUs := 0, ToleranceUs := 3000, Enabled := TRUE, IsSpray := FALSE, CylExtendUs := 40000, CylRetractUs := 40000, NozzleMinOffUs := 0, Capacity := 64, RingSize := 128, OutcomeSize := 15, OutcomeHeaderWords := 3, OutcomeEntryWords := 8);
    Ok := AssertEquals_INT(Expected := 0, Actual := Fired, Message := 'actuator still retracting');
    Fault := F_ActuatorStep(Banks := Banks, BankIndex := 0, Lane := 2, NowUs := 80000, Retracted := FALSE, SensorTimeoutUs := 250000);
    Fired := F_ListFire(Lists := Lists, Banks := Banks, Outcomes := Ring, OutcomeLog := RingState, ListIndex := 0, NowUs := 80000, LeadUs := 0, ToleranceUs := 3000, Enabled := TRUE, IsSpray := FALSE, CylExtendUs := 40000, CylRetractUs := 40000, NozzleMinOffUs := 0, Capacity := 64, RingSize := 128, OutcomeSize := 15, OutcomeHeaderWords := 3, OutcomeEntryWords := 8);
    Ok := AssertEquals_INT(Expected := 1, Actual := Fired, Message := 'fires 1 ms late, within the tolerance');
    Ok := AssertEquals_LINT(Expected := 1000, Actual := Lists[0].LastFiredDelayUs, Message := 'delay recorded');
    Ok := TEST_FINISHED();
END_IF;
IF TEST('ClearCountsMissedAndRemembers') THEN
    Lists := FreshLists; Banks := FreshBanks; Ring := FreshRing; RingState := FreshRingState;
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 51, FireUs := 500000, Lane := 0, DurationMs := 0, NowUs := 0, LeadUs := 0, IsSpray := FALSE);
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 52, FireUs := 500000, Lane := 1, DurationMs := 0, NowUs := 0, LeadUs := 0, IsSpray := FALSE);
    Ok := AssertEquals_INT(Expected := 2, Actual := F_ListClear(Lists := Lists, Outcomes := Ring, OutcomeLog := RingState, ListIndex := 0, NowUs := 0, Capacity := 64, RingSize := 128, OutcomeSize := 15, OutcomeHeaderWords := 3, OutcomeEntryWords := 8), Message := 'two removed');
    Ok := AssertEquals_INT(Expected := 0, Actual := Lists[0].PendingCount, Message := 'empty');
    Ok := AssertEquals_DINT(Expected := 2, Actual := Lists[0].Missed, Message := 'counted missed');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 52, FireUs := 500000, Lane := 1, DurationMs := 0, NowUs := 0, LeadUs := 0, IsSpray := FALSE);
    Ok := AssertTrue(Condition := Res = TR_DUPLICATE, Message := 'a cleared id never fires later');
    Ok := TEST_FINISHED();
END_IF;
IF TEST('RecentRingWraps') THEN
    Lists := FreshLists; Banks := FreshBanks; Ring := FreshRing; RingState := FreshRingState;
    FOR i := 0 TO 128 DO
        Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := INT_TO_UDINT(1000 + i), FireUs := 500000, Lane := 0, DurationMs := 0, NowUs := 0, LeadUs := 0, IsSpray := FALSE);
        Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_CANCEL, Id := INT_TO_UDINT(1000 + i), FireUs := 0, Lane := 0, DurationMs := 0, NowUs := 0, LeadUs := 0, IsSpray := FALSE);
    END_FOR;
    Ok := AssertTrue(Condition := F_RecentContains(Lists := Lists, ListIndex := 0, Id := 1128, RingSize := 128), Message := 'newest remembered');
    Ok := AssertTrue(Condition := F_RecentContains(Lists := Lists, ListIndex := 0, Id := 1001, RingSize := 128), Message := '128th newest remembered');
    Ok := AssertFalse(Condition := F_RecentContains(Lists := Lists, ListIndex := 0, Id := 1000, RingSize := 128), Message := 'oldest overwritten');
    (* 1127 sits in the ring's last slot (Recent[127]): a search that stops one short forgets it *)
    Ok := AssertEquals_UDINT(Expected := 1127, Actual := Lists[0].Recent[127], Message := 'last slot holds 1127');
    Ok := AssertTrue(Condition := F_RecentContains(Lists := Lists, ListIndex := 0, Id := 1127, RingSize := 128), Message := 'id in the last slot remembered');
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 1127, FireUs := 500000, Lane := 0, DurationMs := 0, NowUs := 0, LeadUs := 0, IsSpray := FALSE);
    Ok := AssertTrue(Condition := Res = TR_DUPLICATE, Message := 're-added id from the last slot is DUPLICATE, never a second shot');
    Ok := AssertEquals_INT(Expected := 0, Actual := Lists[0].PendingCount, Message := 'nothing pending after the re-add');
    Ok := TEST_FINISHED();
END_IF;
IF TEST('OutcomeFired') THEN
    Lists := FreshLists; Banks := FreshBanks; Ring := FreshRing; RingState := FreshRingState;
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 70001, FireUs := 5000100000, Lane := 4, DurationMs := 30, NowUs := 5000000000, LeadUs := 0, IsSpray := TRUE);
    Fired := F_ListFire(Lists := Lists, Banks := Banks, Outcomes := Ring, OutcomeLog := RingState, ListIndex := 0, NowUs := 5000099999, LeadUs := 0, ToleranceUs := 3000, Enabled := TRUE, IsSpray := TRUE, CylExtendUs := 0, CylRetractUs := 0, NozzleMinOffUs := 20000, Capacity := 64, RingSize := 128, OutcomeSize := 15, OutcomeHeaderWords := 3, OutcomeEntryWords := 8);
    Ok := AssertEquals_UDINT(Expected := 0, Actual := F_WordsToUdint(High := Ring[0], Low := Ring[1]), Message := 'nothing before it fires');
    Fired := F_ListFire(Lists := Lists, Banks := Banks, Outcomes := Ring, OutcomeLog := RingState, ListIndex := 0, NowUs := 5000100250, LeadUs := 0, ToleranceUs := 3000, Enabled := TRUE, IsSpray := TRUE, CylExtendUs := 0, CylRetractUs := 0, NozzleMinOffUs := 20000, Capacity := 64, RingSize := 128, OutcomeSize := 15, OutcomeHeaderWords := 3, OutcomeEntryWords := 8);
    Ok := AssertEquals_INT(Expected := 1, Actual := Fired, Message := 'fired');
    Ok := AssertEquals_UDINT(Expected := 1, Actual := F_WordsToUdint(High := Ring[0], Low := Ring[1]), Message := 'one outcome since start');
    Ok := AssertEquals_WORD(Expected := 1, Actual := Ring[2], Message := 'entry 1 is written next');
    Ok := AssertEquals_WORD(Expected := F_TargetOutcomeCode(Value := OC_FIRED), Actual := Ring[3], Message := 'entry 0: FIRED');
    Ok := AssertEquals_WORD(Expected := 0, Actual := Ring[4], Message := 'entry 0: list 0');
    Ok := AssertEquals_UDINT(Expected := 70001, Actual := F_WordsToUdint(High := Ring[5], Low := Ring[6]), Message := 'entry 0: id');
    Ok := AssertEquals_LINT(Expected := 5000100250, Actual := F_WordsToLint(W3 := Ring[7], W2 := Ring[8], W1 := Ring[9], W0 := Ring[10]), Message := 'entry 0: the firing scan clock');
    Ok := AssertEquals_UDINT(Expected := 1, Actual := RingState.Total, Message := 'log count');
    Ok := TEST_FINISHED();
END_IF;
IF TEST('OutcomeMissed') THEN
    Lists := FreshLists; Banks := FreshBanks; Ring := FreshRing; RingState := FreshRingState;
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 70002, FireUs := 200000, Lane := 1, DurationMs := 0, NowUs := 0, LeadUs := 10000, IsSpray := FALSE);
    (* due at 190000 while not in AUTO: kept within the tolerance, MISSED after it *)
    Fired := F_ListFire(Lists := Lists, Banks := Banks, Outcomes := Ring, OutcomeLog := RingState, ListIndex := 0, NowUs := 193000, LeadUs := 10000, ToleranceUs := 3000, Enabled := FALSE, IsSpray := FALSE, CylExtendUs := 40000, CylRetractUs := 40000, NozzleMinOffUs := 0, Capacity := 64, RingSize := 128, OutcomeSize := 15, OutcomeHeaderWords := 3, OutcomeEntryWords := 8);
    Ok := AssertEquals_UDINT(Expected := 0, Actual := RingState.Total, Message := 'no outcome within the tolerance');
    Fired := F_ListFire(Lists := Lists, Banks := Banks, Outcomes := Ring, OutcomeLog := RingState, ListIndex := 0, NowUs := 193001, LeadUs := 10000, ToleranceUs := 3000, Enabled := TRUE, IsSpray := FALSE, CylExtendUs := 40000, CylRetractUs := 40000, NozzleMinOffUs := 0, Capacity := 64, RingSize := 128, OutcomeSize := 15, OutcomeHeaderWords := 3, OutcomeEntryWords := 8);
    Ok := AssertEquals_INT(Expected := 0, Actual := Fired, Message := 'never fired late');
    Ok := AssertEquals_UDINT(Expected := 1, Actual := F_WordsToUdint(High := Ring[0], Low := Ring[1]), Message := 'one outcome');
    Ok := AssertEquals_WORD(Expected := F_TargetOutcomeCode(Value := OC_MISSED), Actual := Ring[3], Message := 'entry 0: MISSED');
    Ok := AssertEquals_UDINT(Expected := 70002, Actual := F_WordsToUdint(High := Ring[5], Low := Ring[6]), Message := 'entry 0: id');
    Ok := AssertEquals_LINT(Expected := 193001, Actual := F_WordsToLint(W3 := Ring[7], W2 := Ring[8], W1 := Ring[9], W0 := Ring[10]), Message := 'entry 0: the scan that gave it up');
    Ok := AssertEquals_DINT(Expected := 1, Actual := Lists[0].Missed, Message := 'missed counter');
    Ok := TEST_FINISHED();
END_IF;
IF TEST('OutcomeCleared') THEN
    Lists := FreshLists; Banks := FreshBanks; Ring := FreshRing; RingState := FreshRingState;
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 70003, FireUs := 500000, Lane := 0, DurationMs := 0, NowUs := 0, LeadUs := 0, IsSpray := FALSE);
    Res := F_TestApply(Lists := Lists, Banks := Banks, Op := MBX_ADD, Id := 70004, FireUs := 600000, Lane := 1, DurationMs := 0, NowUs := 0, LeadUs := 0, IsSpray := FALSE);
    Lists[2] := Lists[0];   (* the same two ids in the spray list: the list index is reported *)
    Removed := F_ListClear(Lists := Lists, Outcomes := Ring, OutcomeLog := RingState, ListIndex := 2, NowUs := 300000, Capacity := 64, RingSize := 128, OutcomeSize := 15, OutcomeHeaderWords := 3, OutcomeEntryWords := 8);
    Ok := AssertEquals_INT(Expected := 2, Actual := Removed, Message := 'two cleared');
    Ok := AssertEquals_UDINT(Expected := 2, Actual := F_WordsToUdint(High := Ring[0], Low := Ring[1]), Message := 'two outcomes');
    Ok := AssertEquals_WORD(Expected := 2, Actual := Ring[2], Message := 'entry 2 next');
    Ok := AssertEquals_WORD(Expected := F_TargetOutcomeCode(Value := OC_CLEARED), Actual := Ring[3], Message := 'entry 0: CLEARED');
    Ok := AssertEquals_WORD(Expected := 2, Actual := Ring[4], Message := 'entry 0: spray list');
    Ok := AssertEquals_UDINT(Expected := 70003, Actual := F_WordsToUdint(High := Ring[5], Low := Ring[6]), Message := 'entry 0: id');
    Ok := AssertEquals_LINT(Expected := 300000, Actual := F_WordsToLint(W3 := Ring[7], W2 := Ring[8], W1 := Ring[9], W0 := Ring[10]), Message := 'entry 0: the clearing scan');
    Ok := AssertEquals_WORD(Expected := F_TargetOutcomeCode(Value := OC_CLEARED), Actual := Ring[11], Message := 'entry 1: CLEARED');
    Ok := AssertEquals_UDINT(Expected := 70004, Actual := F_WordsToUdint(High := Ring[13], Low := Ring[14]), Message := 'entry 1: id');
    Removed := F_ListClear(Lists := Lists, Outcomes := Ring, OutcomeLog := RingState, ListIndex := 2, NowUs := 301000, Capacity := 64, RingSize := 128, OutcomeSize := 15, OutcomeHeaderWords := 3, OutcomeEntryWords := 8);
    Ok := AssertEquals_UDINT(Expected := 2, Actual := RingState.Total, Message := 'clearing an empty list adds nothing');
    Ok := TEST_FINISHED();
END_IF;
IF TEST('OutcomeRingWrapsAndCounts') THEN
    Ring := FreshRing; RingState := FreshRingState;
    FOR i := 1 TO 17 DO
        Count := F_OutcomeAppend(Ring := Ring, State := RingState, Outcome := OC_FIRED, ListIndex := 1, Id := INT_TO_UDINT(i) + 80000, EventUs := INT_TO_LINT(i) * 1000, RingSize := 15, HeaderWords := 3, EntryWords := 8);
        Ok := AssertEquals_UDINT(Expected := INT_TO_UDINT(i), Actual := Count, Message := 'returns the count');
    END_FOR;
    Ok := AssertEquals_UDINT(Expected := 17, Actual := F_WordsToUdint(High := Ring[0], Low := Ring[1]), Message := 'counts every outcome');
    Ok := AssertEquals_WORD(Expected := 2, Actual := Ring[2], Message := '17 mod 15: entry 2 next (the oldest)');
    Ok := AssertEquals_UDINT(Expected := 80016, Actual := F_WordsToUdint(High := Ring[5], Low := Ring[6]), Message := 'entry 0 overwritten by the 16th');
    Ok := AssertEquals_UDINT(Expected := 80017, Actual := F_WordsToUdint(High := Ring[13], Low := Ring[14]), Message := 'entry 1 holds the 17th');
    Ok := AssertEquals_UDINT(Expected := 80003, Actual := F_WordsToUdint(High := Ring[21], Low := Ring[22]), Message := 'entry 2 holds the oldest kept, the 3rd');
    Ok := AssertEquals_LINT(Expected := 3000, Actual := F_WordsToLint(W3 := Ring[23], W2 := Ring[24], W1 := Ring[25], W0 := Ring[26]), Message := 'its time');
    Ok := AssertEquals_UDINT(Expected := 80015, Actual := F_WordsToUdint(High := Ring[3 + 14 * 8 + 2], Low := Ring[3 + 14 * 8 + 3]), Message := 'last entry holds the 15th');
    Ok := AssertEquals_WORD(Expected := 1, Actual := Ring[3 + 14 * 8 + 1], Message := 'list 1');
    (* the count is a UDINT that wraps to 0; the gateway counts modulo 2^32 *)
    RingState.Total := UDINT#4294967295;
    Count := F_OutcomeAppend(Ring := Ring, State := RingState, Outcome := OC_MISSED, ListIndex := 0, Id := 90000, EventUs := LINT#-1, RingSize := 15, HeaderWords := 3, EntryWords := 8);
    Ok := AssertEquals_UDINT(Expected := 0, Actual := Count, Message := 'count wraps to 0');
    Ok := AssertEquals_WORD(Expected := 0, Actual := Ring[0], Message := 'high word 0');
    Ok := AssertEquals_WORD(Expected := 0, Actual := Ring[1], Message := 'low word 0');
    Ok := AssertEquals_LINT(Expected := -1, Actual := F_WordsToLint(W3 := Ring[23], W2 := Ring[24], W1 := Ring[25], W0 := Ring[26]), Message := 'a negative time in twos complement');
    Ok := TEST_FINISHED();
END_IF;
END_FUNCTION_BLOCK
