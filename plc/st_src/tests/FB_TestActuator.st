(* FB_TestActuator: shot sequencing of one actuator (F_ActuatorStart / F_ActuatorStep / F_ActuatorOff). *)
FUNCTION_BLOCK FB_TestActuator
VAR
    Banks : T_Banks;
    FreshBanks : T_Banks;
    Ok : BOOL;
    Fault : BOOL;
END_VAR
IF TEST('ShotTiming') THEN
    Banks := FreshBanks;
    Ok := AssertTrue(Condition := F_ActuatorStart(Banks := Banks, BankIndex := 0, Lane := 0, NowUs := 1000, OnUs := 40000, RecoverUs := 30000), Message := 'READY actuator starts');
    Ok := AssertTrue(Condition := Banks[0].Act[0].ValveOn, Message := 'valve on');
    Ok := AssertEquals_LINT(Expected := 71000, Actual := Banks[0].Act[0].BusyUntilUs, Message := 'busy until start + on + recover');
    Ok := AssertFalse(Condition := F_ActuatorStart(Banks := Banks, BankIndex := 0, Lane := 0, NowUs := 2000, OnUs := 40000, RecoverUs := 30000), Message := 'busy actuator refuses');
    Ok := AssertEquals_DINT(Expected := 1, Actual := Banks[0].Act[0].Shots, Message := 'one shot counted');
    Fault := F_ActuatorStep(Banks := Banks, BankIndex := 0, Lane := 0, NowUs := 40999, Retracted := FALSE, SensorTimeoutUs := 250000);
    Ok := AssertTrue(Condition := Banks[0].Act[0].ValveOn, Message := 'still on 1 us before the end');
    Fault := F_ActuatorStep(Banks := Banks, BankIndex := 0, Lane := 0, NowUs := 41000, Retracted := FALSE, SensorTimeoutUs := 250000);
    Ok := AssertFalse(Condition := Banks[0].Act[0].ValveOn, Message := 'off at start + on time');
    Ok := AssertTrue(Condition := Banks[0].Act[0].Phase = ACT_RECOVER, Message := 'recovering');
    Fault := F_ActuatorStep(Banks := Banks, BankIndex := 0, Lane := 0, NowUs := 70999, Retracted := FALSE, SensorTimeoutUs := 250000);
    Ok := AssertTrue(Condition := Banks[0].Act[0].Phase = ACT_RECOVER, Message := 'recover time not over');
    Ok := AssertFalse(Condition := F_ActuatorStart(Banks := Banks, BankIndex := 0, Lane := 0, NowUs := 70999, OnUs := 40000, RecoverUs := 30000), Message := 'no shot while recovering');
    Fault := F_ActuatorStep(Banks := Banks, BankIndex := 0, Lane := 0, NowUs := 71000, Retracted := FALSE, SensorTimeoutUs := 250000);
    Ok := AssertTrue(Condition := Banks[0].Act[0].Phase = ACT_READY, Message := 'ready after recover time');
    Ok := AssertFalse(Condition := Fault, Message := 'no fault without sensor');
    Ok := TEST_FINISHED();
END_IF;
IF TEST('RetractedSensor') THEN
    Banks := FreshBanks;
    Banks[0].Act[0].UseSensor := TRUE;
    Ok := F_ActuatorStart(Banks := Banks, BankIndex := 0, Lane := 0, NowUs := 0, OnUs := 40000, RecoverUs := 30000);
    Fault := F_ActuatorStep(Banks := Banks, BankIndex := 0, Lane := 0, NowUs := 40000, Retracted := FALSE, SensorTimeoutUs := 250000);
    Fault := F_ActuatorStep(Banks := Banks, BankIndex := 0, Lane := 0, NowUs := 100000, Retracted := FALSE, SensorTimeoutUs := 250000);
    Ok := AssertTrue(Condition := Banks[0].Act[0].Phase = ACT_RECOVER, Message := 'sensor mode ignores the retract time');
    Fault := F_ActuatorStep(Banks := Banks, BankIndex := 0, Lane := 0, NowUs := 120000, Retracted := TRUE, SensorTimeoutUs := 250000);
    Ok := AssertTrue(Condition := Banks[0].Act[0].Phase = ACT_READY, Message := 'ready when the sensor reports retracted');
    Ok := AssertFalse(Condition := Fault, Message := 'no fault');
    Ok := TEST_FINISHED();
END_IF;
IF TEST('SensorTimeout') THEN
    Banks := FreshBanks;
    Banks[0].Act[0].UseSensor := TRUE;
    Ok := F_ActuatorStart(Banks := Banks, BankIndex := 0, Lane := 0, NowUs := 0, OnUs := 40000, RecoverUs := 30000);
    Fault := F_ActuatorStep(Banks := Banks, BankIndex := 0, Lane := 0, NowUs := 40000, Retracted := FALSE, SensorTimeoutUs := 250000);
    Fault := F_ActuatorStep(Banks := Banks, BankIndex := 0, Lane := 0, NowUs := 289999, Retracted := FALSE, SensorTimeoutUs := 250000);
    Ok := AssertFalse(Condition := Fault, Message := 'no fault before the timeout');
    Fault := F_ActuatorStep(Banks := Banks, BankIndex := 0, Lane := 0, NowUs := 290000, Retracted := FALSE, SensorTimeoutUs := 250000);
    Ok := AssertTrue(Condition := Fault, Message := 'fault at valve off + timeout');
    Ok := AssertTrue(Condition := Banks[0].Act[0].Phase = ACT_RECOVER, Message := 'stays unavailable');
    Ok := AssertFalse(Condition := Banks[0].Act[0].ValveOn, Message := 'valve off');
    Ok := TEST_FINISHED();
END_IF;
IF TEST('OffCutsShot') THEN
    Banks := FreshBanks;
    Ok := F_ActuatorStart(Banks := Banks, BankIndex := 0, Lane := 0, NowUs := 0, OnUs := 40000, RecoverUs := 30000);
    Ok := AssertTrue(Condition := F_ActuatorOff(Banks := Banks, BankIndex := 0, Lane := 0, NowUs := 10000, SensorTimeoutUs := 250000), Message := 'a running shot is cut');
    Ok := AssertFalse(Condition := Banks[0].Act[0].ValveOn, Message := 'valve off at once');
    Fault := F_ActuatorStep(Banks := Banks, BankIndex := 0, Lane := 0, NowUs := 39999, Retracted := FALSE, SensorTimeoutUs := 250000);
    Ok := AssertTrue(Condition := Banks[0].Act[0].Phase = ACT_RECOVER, Message := 'retract time counted from the cut');
    Fault := F_ActuatorStep(Banks := Banks, BankIndex := 0, Lane := 0, NowUs := 40000, Retracted := FALSE, SensorTimeoutUs := 250000);
    Ok := AssertTrue(Condition := Banks[0].Act[0].Phase = ACT_READY, Message := 'ready after it');
    Ok := AssertFalse(Condition := F_ActuatorOff(Banks := Banks, BankIndex := 0, Lane := 0, NowUs := 50000, SensorTimeoutUs := 250000), Message := 'nothing to cut');
    Ok := TEST_FINISHED();
END_IF;
END_FUNCTION_BLOCK
