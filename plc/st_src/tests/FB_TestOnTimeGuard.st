(* FB_TestOnTimeGuard: maximum on-time of the valves. *)
FUNCTION_BLOCK FB_TestOnTimeGuard
VAR
    Guard : FB_OnTimeGuard;
    Valve : T_ActuatorBits;
    Ok : BOOL;
    NozzleGuard : FB_OnTimeGuard;   (* fresh instances: the tests above leave valves on *)
    Bits : T_ActuatorBits;
END_VAR
IF TEST('CylinderLimit') THEN
    Valve[4] := TRUE;
    Guard(Valve := Valve, NowUs := 0, PublishedUs := 0, CylMaxOnUs := 200000, NozzleMaxOnUs := 300000, FirstNozzle := 18);
    Guard(Valve := Valve, NowUs := 199999, PublishedUs := 0, CylMaxOnUs := 200000, NozzleMaxOnUs := 300000, FirstNozzle := 18);
    Ok := AssertFalse(Condition := Guard.Tripped, Message := 'below the limit');
    Ok := AssertTrue(Condition := Valve[4], Message := 'left on');
    Guard(Valve := Valve, NowUs := 200000, PublishedUs := 199999, CylMaxOnUs := 200000, NozzleMaxOnUs := 300000, FirstNozzle := 18);
    Ok := AssertTrue(Condition := Guard.Tripped, Message := 'tripped at the limit');
    Ok := AssertFalse(Condition := Valve[4], Message := 'switched off');
    Ok := AssertEquals_INT(Expected := 4, Actual := Guard.TrippedIndex, Message := 'names the valve');
    Guard(Valve := Valve, NowUs := 201000, PublishedUs := 200000, CylMaxOnUs := 200000, NozzleMaxOnUs := 300000, FirstNozzle := 18);
    Ok := AssertFalse(Condition := Guard.Tripped, Message := 'trip is per scan');
    Ok := TEST_FINISHED();
END_IF;
IF TEST('NozzleLimitAndRestart') THEN
    Valve[20] := TRUE;
    Guard(Valve := Valve, NowUs := 1000000, PublishedUs := 1000000, CylMaxOnUs := 200000, NozzleMaxOnUs := 300000, FirstNozzle := 18);
    Guard(Valve := Valve, NowUs := 1250000, PublishedUs := 1000000, CylMaxOnUs := 200000, NozzleMaxOnUs := 300000, FirstNozzle := 18);
    Ok := AssertFalse(Condition := Guard.Tripped, Message := 'nozzle limit is longer than the cylinder one');
    Valve[20] := FALSE;
    Guard(Valve := Valve, NowUs := 1260000, PublishedUs := 1250000, CylMaxOnUs := 200000, NozzleMaxOnUs := 300000, FirstNozzle := 18);
    Valve[20] := TRUE;
    Guard(Valve := Valve, NowUs := 1270000, PublishedUs := 1270000, CylMaxOnUs := 200000, NozzleMaxOnUs := 300000, FirstNozzle := 18);
    Guard(Valve := Valve, NowUs := 1569999, PublishedUs := 1270000, CylMaxOnUs := 200000, NozzleMaxOnUs := 300000, FirstNozzle := 18);
    Ok := AssertFalse(Condition := Guard.Tripped, Message := 'the on time restarts after an off');
    Guard(Valve := Valve, NowUs := 1570000, PublishedUs := 1569999, CylMaxOnUs := 200000, NozzleMaxOnUs := 300000, FirstNozzle := 18);
    Ok := AssertTrue(Condition := Guard.Tripped, Message := 'nozzle tripped at its limit');
    Ok := TEST_FINISHED();
END_IF;
IF TEST('FirstNozzleGetsTheNozzleLimit') THEN
    (* valve 18 is nozzle 0: a legal 250 ms spray must not trip at the cylinders' 200 ms; valve 17
       (the last cylinder) trips at 200 ms *)
    Bits[17] := TRUE;
    Bits[18] := TRUE;
    NozzleGuard(Valve := Bits, NowUs := 0, PublishedUs := 0, CylMaxOnUs := 200000, NozzleMaxOnUs := 300000, FirstNozzle := 18);
    NozzleGuard(Valve := Bits, NowUs := 200000, PublishedUs := 199000, CylMaxOnUs := 200000, NozzleMaxOnUs := 300000, FirstNozzle := 18);
    Ok := AssertTrue(Condition := NozzleGuard.Tripped, Message := 'last cylinder tripped at the cylinder limit');
    Ok := AssertEquals_INT(Expected := 17, Actual := NozzleGuard.TrippedIndex, Message := 'the cylinder is named');
    Ok := AssertFalse(Condition := Bits[17], Message := 'cylinder switched off');
    Ok := AssertTrue(Condition := Bits[18], Message := 'nozzle 0 left on at 200 ms');
    NozzleGuard(Valve := Bits, NowUs := 250000, PublishedUs := 249000, CylMaxOnUs := 200000, NozzleMaxOnUs := 300000, FirstNozzle := 18);
    Ok := AssertFalse(Condition := NozzleGuard.Tripped, Message := 'nozzle 0 at 250 ms: no trip');
    Ok := AssertTrue(Condition := Bits[18], Message := 'nozzle 0 still on at 250 ms');
    NozzleGuard(Valve := Bits, NowUs := 299999, PublishedUs := 299000, CylMaxOnUs := 200000, NozzleMaxOnUs := 300000, FirstNozzle := 18);
    Ok := AssertFalse(Condition := NozzleGuard.Tripped, Message := 'nozzle 0 below its limit');
    NozzleGuard(Valve := Bits, NowUs := 300000, PublishedUs := 299999, CylMaxOnUs := 200000, NozzleMaxOnUs := 300000, FirstNozzle := 18);
    Ok := AssertTrue(Condition := NozzleGuard.Tripped, Message := 'nozzle 0 tripped at the nozzle limit');
    Ok := AssertEquals_INT(Expected := 18, Actual := NozzleGuard.TrippedIndex, Message := 'nozzle 0 is named');
    Ok := TEST_FINISHED();
END_IF;
END_FUNCTION_BLOCK
