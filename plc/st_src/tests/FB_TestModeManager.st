(* FB_TestModeManager: modes, fault latch and acknowledge. The CommandWord bits are passed as
   the program passes GVL_Param's CommandBit* (bit 0 acknowledge, 1 AUTO, 2 MANUAL, 3 SAFE). *)
FUNCTION_BLOCK FB_TestModeManager
VAR
    Mm : FB_ModeManager;
    Mm3 : FB_ModeManager;
    Mm4 : FB_ModeManager;
    Mm5 : FB_ModeManager;
    Ok : BOOL;
END_VAR
IF TEST('StartsSafeAndEntersAuto') THEN
    Mm(CommandWord := 0, EStopOk := TRUE, MachineEnable := TRUE, HeartbeatOk := TRUE, ClockSyncOk := FALSE, MaxOnTrip := FALSE, SensorFault := FALSE, NowUs := 0, BitAckFault := 16#0001, BitAuto := 16#0002, BitManual := 16#0004, BitSafe := 16#0008);
    Ok := AssertTrue(Condition := Mm.ModeNow = MODE_SAFE, Message := 'starts in SAFE');
    Mm(CommandWord := 2, EStopOk := TRUE, MachineEnable := TRUE, HeartbeatOk := TRUE, ClockSyncOk := FALSE, MaxOnTrip := FALSE, SensorFault := FALSE, NowUs := 1000, BitAckFault := 16#0001, BitAuto := 16#0002, BitManual := 16#0004, BitSafe := 16#0008);
    Ok := AssertTrue(Condition := Mm.ModeNow = MODE_SAFE, Message := 'no AUTO without clock sync');
    Mm(CommandWord := 0, EStopOk := TRUE, MachineEnable := TRUE, HeartbeatOk := TRUE, ClockSyncOk := TRUE, MaxOnTrip := FALSE, SensorFault := FALSE, NowUs := 2000, BitAckFault := 16#0001, BitAuto := 16#0002, BitManual := 16#0004, BitSafe := 16#0008);
    Mm(CommandWord := 2, EStopOk := TRUE, MachineEnable := TRUE, HeartbeatOk := TRUE, ClockSyncOk := TRUE, MaxOnTrip := FALSE, SensorFault := FALSE, NowUs := 3000, BitAckFault := 16#0001, BitAuto := 16#0002, BitManual := 16#0004, BitSafe := 16#0008);
    Ok := AssertTrue(Condition := Mm.ModeNow = MODE_AUTO, Message := 'AUTO on the rising edge of bit 1');
    Ok := AssertTrue(Condition := Mm.Fault = FLT_NONE, Message := 'no fault');
    Ok := TEST_FINISHED();
END_IF;
IF TEST('FaultLatchAndAck') THEN
    Mm(CommandWord := 2, EStopOk := TRUE, MachineEnable := TRUE, HeartbeatOk := TRUE, ClockSyncOk := FALSE, MaxOnTrip := FALSE, SensorFault := FALSE, NowUs := 4000, BitAckFault := 16#0001, BitAuto := 16#0002, BitManual := 16#0004, BitSafe := 16#0008);
    Ok := AssertTrue(Condition := Mm.ModeNow = MODE_SAFE, Message := 'clock sync lost in AUTO: SAFE');
    Ok := AssertTrue(Condition := Mm.EnteredSafe, Message := 'entered SAFE this scan');
    Ok := AssertTrue(Condition := Mm.Fault = FLT_CLOCK_SYNC, Message := 'fault latched');
    Ok := AssertEquals_LINT(Expected := 4000, Actual := Mm.LastFaultUs, Message := 'when');
    Mm(CommandWord := 2, EStopOk := FALSE, MachineEnable := TRUE, HeartbeatOk := TRUE, ClockSyncOk := FALSE, MaxOnTrip := FALSE, SensorFault := FALSE, NowUs := 3000, BitAckFault := 16#0001, BitAuto := 16#0002, BitManual := 16#0004, BitSafe := 16#0008);
    Ok := AssertTrue(Condition := Mm.Fault = FLT_CLOCK_SYNC, Message := 'first cause kept');
    Mm(CommandWord := 3, EStopOk := TRUE, MachineEnable := TRUE, HeartbeatOk := TRUE, ClockSyncOk := FALSE, MaxOnTrip := FALSE, SensorFault := FALSE, NowUs := 6000, BitAckFault := 16#0001, BitAuto := 16#0002, BitManual := 16#0004, BitSafe := 16#0008);
    Ok := AssertTrue(Condition := Mm.Fault = FLT_CLOCK_SYNC, Message := 'ack refused while the cause persists');
    Mm(CommandWord := 2, EStopOk := TRUE, MachineEnable := TRUE, HeartbeatOk := TRUE, ClockSyncOk := TRUE, MaxOnTrip := FALSE, SensorFault := FALSE, NowUs := 7000, BitAckFault := 16#0001, BitAuto := 16#0002, BitManual := 16#0004, BitSafe := 16#0008);
    Mm(CommandWord := 3, EStopOk := TRUE, MachineEnable := TRUE, HeartbeatOk := TRUE, ClockSyncOk := TRUE, MaxOnTrip := FALSE, SensorFault := FALSE, NowUs := 8000, BitAckFault := 16#0001, BitAuto := 16#0002, BitManual := 16#0004, BitSafe := 16#0008);
    Ok := AssertTrue(Condition := Mm.Fault = FLT_NONE, Message := 'ack clears once the cause is gone');
    Ok := AssertTrue(Condition := Mm.LastFault = FLT_CLOCK_SYNC, Message := 'last fault kept');
    Ok := AssertTrue(Condition := Mm.ModeNow = MODE_SAFE, Message := 'ack does not restart');
    Mm(CommandWord := 0, EStopOk := TRUE, MachineEnable := TRUE, HeartbeatOk := TRUE, ClockSyncOk := TRUE, MaxOnTrip := FALSE, SensorFault := FALSE, NowUs := 9000, BitAckFault := 16#0001, BitAuto := 16#0002, BitManual := 16#0004, BitSafe := 16#0008);
    Mm(CommandWord := 2, EStopOk := TRUE, MachineEnable := TRUE, HeartbeatOk := TRUE, ClockSyncOk := TRUE, MaxOnTrip := FALSE, SensorFault := FALSE, NowUs := 10000, BitAckFault := 16#0001, BitAuto := 16#0002, BitManual := 16#0004, BitSafe := 16#0008);
    Ok := AssertTrue(Condition := Mm.ModeNow = MODE_AUTO, Message := 'AUTO again');
    Ok := AssertEquals_DINT(Expected := 1, Actual := Mm.FaultCount, Message := 'one fault counted');
    Ok := TEST_FINISHED();
END_IF;
IF TEST('ManualWithoutClockSyncAndSafeRequest') THEN
    Mm3(CommandWord := 4, EStopOk := TRUE, MachineEnable := TRUE, HeartbeatOk := TRUE, ClockSyncOk := FALSE, MaxOnTrip := FALSE, SensorFault := FALSE, NowUs := 0, BitAckFault := 16#0001, BitAuto := 16#0002, BitManual := 16#0004, BitSafe := 16#0008);
    Ok := AssertTrue(Condition := Mm3.ModeNow = MODE_MANUAL, Message := 'MANUAL needs no clock sync');
    Mm3(CommandWord := 4, EStopOk := TRUE, MachineEnable := TRUE, HeartbeatOk := TRUE, ClockSyncOk := FALSE, MaxOnTrip := FALSE, SensorFault := FALSE, NowUs := 1000, BitAckFault := 16#0001, BitAuto := 16#0002, BitManual := 16#0004, BitSafe := 16#0008);
    Ok := AssertTrue(Condition := Mm3.ModeNow = MODE_MANUAL, Message := 'stays MANUAL without clock sync');
    Mm3(CommandWord := 12, EStopOk := TRUE, MachineEnable := TRUE, HeartbeatOk := TRUE, ClockSyncOk := FALSE, MaxOnTrip := FALSE, SensorFault := FALSE, NowUs := 2000, BitAckFault := 16#0001, BitAuto := 16#0002, BitManual := 16#0004, BitSafe := 16#0008);
    Ok := AssertTrue(Condition := Mm3.ModeNow = MODE_SAFE, Message := 'bit 3 requests SAFE');
    Ok := AssertTrue(Condition := Mm3.Fault = FLT_NONE, Message := 'without a fault');
    Ok := TEST_FINISHED();
END_IF;
IF TEST('GuardTripsInAnyMode') THEN
    Mm4(CommandWord := 0, EStopOk := FALSE, MachineEnable := FALSE, HeartbeatOk := FALSE, ClockSyncOk := FALSE, MaxOnTrip := FALSE, SensorFault := FALSE, NowUs := 0, BitAckFault := 16#0001, BitAuto := 16#0002, BitManual := 16#0004, BitSafe := 16#0008);
    Ok := AssertTrue(Condition := Mm4.Fault = FLT_NONE, Message := 'conditions alone latch nothing in SAFE');
    Mm4(CommandWord := 0, EStopOk := FALSE, MachineEnable := FALSE, HeartbeatOk := FALSE, ClockSyncOk := FALSE, MaxOnTrip := TRUE, SensorFault := FALSE, NowUs := 1000, BitAckFault := 16#0001, BitAuto := 16#0002, BitManual := 16#0004, BitSafe := 16#0008);
    Ok := AssertTrue(Condition := Mm4.Fault = FLT_MAX_ON_TIME, Message := 'max on-time latched in SAFE');
    Ok := TEST_FINISHED();
END_IF;
IF TEST('AckRefusedInTheScanTheGuardStillTrips') THEN
    (* the acknowledge itself is refused in a scan the guard still trips (not cleared for that
       scan and latched again by the next one: FaultCount counts one fault) *)
    Mm5(CommandWord := 0, EStopOk := TRUE, MachineEnable := TRUE, HeartbeatOk := TRUE, ClockSyncOk := TRUE, MaxOnTrip := TRUE, SensorFault := FALSE, NowUs := 0, BitAckFault := 16#0001, BitAuto := 16#0002, BitManual := 16#0004, BitSafe := 16#0008);
    Mm5(CommandWord := 1, EStopOk := TRUE, MachineEnable := TRUE, HeartbeatOk := TRUE, ClockSyncOk := TRUE, MaxOnTrip := TRUE, SensorFault := FALSE, NowUs := 1000, BitAckFault := 16#0001, BitAuto := 16#0002, BitManual := 16#0004, BitSafe := 16#0008);
    Ok := AssertTrue(Condition := Mm5.Fault = FLT_MAX_ON_TIME, Message := 'ack refused while the guard trips');
    Ok := AssertEquals_DINT(Expected := 1, Actual := Mm5.FaultCount, Message := 'one fault counted');
    Mm5(CommandWord := 0, EStopOk := TRUE, MachineEnable := TRUE, HeartbeatOk := TRUE, ClockSyncOk := TRUE, MaxOnTrip := FALSE, SensorFault := FALSE, NowUs := 2000, BitAckFault := 16#0001, BitAuto := 16#0002, BitManual := 16#0004, BitSafe := 16#0008);
    Mm5(CommandWord := 1, EStopOk := TRUE, MachineEnable := TRUE, HeartbeatOk := TRUE, ClockSyncOk := TRUE, MaxOnTrip := FALSE, SensorFault := FALSE, NowUs := 3000, BitAckFault := 16#0001, BitAuto := 16#0002, BitManual := 16#0004, BitSafe := 16#0008);
    Ok := AssertTrue(Condition := Mm5.Fault = FLT_NONE, Message := 'ack clears once the guard is quiet');
    Ok := TEST_FINISHED();
END_IF;
END_FUNCTION_BLOCK
