(* FB_TestHeartbeat: the gateway watchdog. *)
FUNCTION_BLOCK FB_TestHeartbeat
VAR
    Hb : FB_Heartbeat;
    Ok : BOOL;
END_VAR
IF TEST('WatchdogTimeout') THEN
    Hb(Value := 0, NowUs := 0, TimeoutUs := 500000);
    Ok := AssertFalse(Condition := Hb.Ok, Message := 'not ok before the first change');
    Hb(Value := 1, NowUs := 1000, TimeoutUs := 500000);
    Ok := AssertTrue(Condition := Hb.Ok, Message := 'ok after a change');
    Hb(Value := 1, NowUs := 500999, TimeoutUs := 500000);
    Ok := AssertTrue(Condition := Hb.Ok, Message := 'ok just before the timeout');
    Hb(Value := 1, NowUs := 501000, TimeoutUs := 500000);
    Ok := AssertFalse(Condition := Hb.Ok, Message := 'lost at the timeout');
    Hb(Value := 2, NowUs := 600000, TimeoutUs := 500000);
    Ok := AssertTrue(Condition := Hb.Ok, Message := 'back with the next change');
    Hb(Value := 1, NowUs := 700000, TimeoutUs := 500000);
    Ok := AssertTrue(Condition := Hb.Ok, Message := 'any change counts (wrap, restart)');
    Ok := TEST_FINISHED();
END_IF;
END_FUNCTION_BLOCK
