(* PRG_Main: the weed-control PLC program, one scan per MainTask cycle.
   Order of a scan (the PLC clock is read once, first, and used for every decision of the scan):
     1. clock, clock echo, session echo, effective timings (registers clamped);
     2. on-time guard on the outputs as published (read back), heartbeat watchdog, actuator
        sequencing (ON -> RECOVER -> READY, sensor timeouts);
     3. mode manager (faults, acknowledge, mode requests); SAFE: lists cleared, valves off;
     4. mailbox batch (at most one per scan), then firing of the due targets of the 3 lists;
        every target that fires, is missed or cleared goes into OutcomeRing (F_OutcomeAppend);
     5. manual valve checks;
     6. outputs (all off unless AUTO or MANUAL), diagnostics.
   Lists and actuator states are arrays of structs (MatIEC rejects arrays of FB instances):
   Lists[0] / Banks[0] front stamp rank (cylinders 0..8), Lists[1] / Banks[1] rear stamp rank
   (cylinders 9..17), Lists[2] / Banks[2] sprayers (nozzles 0..8). *)
PROGRAM PRG_Main
VAR_EXTERNAL CONSTANT
    ListCount : INT;
    LanesPerRank : INT;
    ListCapacity : INT;
    RecentIdCount : INT;
    CountersPerList : INT;
    OutcomeRingSize : INT;
    OutcomeHeaderWords : INT;
    OutcomeEntryWords : INT;
    MaxLeadTimeUs : DINT;
    FireToleranceUs : LINT;
    CylExtendDefaultMs : INT;
    CylExtendMinMs : INT;
    CylExtendMaxMs : INT;
    CylRetractDefaultMs : INT;
    CylRetractMinMs : INT;
    CylRetractMaxMs : INT;
    CylSensorTimeoutMs : INT;
    CylMaxOnMs : INT;
    NozzleMinOffDefaultMs : INT;
    NozzleMinOffMinMs : INT;
    NozzleMinOffMaxMs : INT;
    NozzleMaxOnMs : INT;
    WatchdogTimeoutMs : INT;
    MbxMaxRecords : INT;
    MbxHeaderWords : INT;
    MbxRecordWords : INT;
    MbxOpAdd : WORD;
    MbxOpUpdate : WORD;
    MbxOpCancel : WORD;
    SprayMaxMs : INT;
    MaxAheadUs : LINT;
    ManualMaxPulseMs : INT;
    ManualKindCylinder : WORD;
    ManualKindNozzle : WORD;
    ManualKindRank : WORD;
    ListIndexFrontStamp : INT;
    ListIndexRearStamp : INT;
    ListIndexSpray : INT;
    CommandBitAckFault : WORD;
    CommandBitAuto : WORD;
    CommandBitManual : WORD;
    CommandBitSafe : WORD;
    StatusBitAuto : WORD;
    StatusBitManual : WORD;
    StatusBitSafe : WORD;
    StatusBitFaultLatched : WORD;
    StatusBitEstopActive : WORD;
    StatusBitMachineEnabled : WORD;
    StatusBitMachineStopped : WORD;
    StatusBitHeartbeatOk : WORD;
    StatusBitClockSyncValid : WORD;
END_VAR
VAR_EXTERNAL
    (* GVL_Io *)
    EStopOk : BOOL;
    MachineEnable : BOOL;
    MachineStopped : BOOL;
    CylRetracted : T_CylinderBits;
    CylinderValve : T_CylinderBits;
    NozzleValve : T_NozzleBits;
    (* GVL_Gateway *)
    MbxRequest : T_MbxRequest;
    HeartbeatIn : WORD;
    ClockSyncValid : WORD;
    GatewaySession : WORD;
    ClockEchoRequest : WORD;
    CommandWord : WORD;
    ManualRequest : T_ManualRequest;
    CylExtendMs : T_RankWords;
    CylRetractMs : T_RankWords;
    NozzleMinOffMs : WORD;
    LeadTimeUs : T_ListDints;
    CylSensorMask : DWORD;
    PlatformClockSource : LINT;
    (* GVL_Status *)
    MbxResult : T_MbxResult;
    SessionEcho : WORD;
    ClockEchoReply : WORD;
    StatusWord : WORD;
    Mode : WORD;
    FaultCode : WORD;
    LastFault : WORD;
    ManualResult : T_ManualResult;
    PendingCount : T_ListWords;
    OutcomeRing : T_OutcomeRing;
    ScanTimeUs : DINT;
    ListCounters : T_ListCounters;
    ShotCount : T_ShotCounts;
    LastFireId : T_ListUdints;
    LeadTimeAppliedUs : T_ListDints;
    FaultCount : DINT;
    ClockEchoUs : LINT;
    PlcClockUs : LINT;
    LastFireUs : T_ListLints;
    LastFaultUs : LINT;
END_VAR
VAR
    Lists : T_Lists;   (* front, rear, spray *)
    Banks : T_Banks;         (* actuators of each list, index = lane *)
    Timing : T_Timings;  (* effective timing of this scan *)
    OutcomeLog : ST_OutcomeLog;     (* state of OutcomeRing *)
    Outcomes : T_OutcomeRing;       (* working copy of OutcomeRing, published when OutcomeLog.Total moved: MatIEC generates no valid C for a VAR_EXTERNAL passed to a function's VAR_IN_OUT *)
    PublishedTotal : UDINT := 0;    (* OutcomeLog.Total when OutcomeRing was last published *)
    Heartbeat : FB_Heartbeat;
    ModeManager : FB_ModeManager;
    Mailbox : FB_Mailbox;
    Manual : FB_ManualCheck;
    Guard : FB_OnTimeGuard;
    ValveState : T_ActuatorBits;      (* outputs read back at scan start for the guard: cylinders 0..17, nozzles 18..26 *)
    NowUs : LINT;                           (* PLC clock of this scan *)
    SensorTimeoutUs : LINT;
    SensorFault : BOOL;
    PreviousScanUs : LINT := 0;             (* PLC clock of the previous scan: when the outputs read back were written *)
    IsAuto : BOOL;
    OutputsEnabled : BOOL;
    AnyPending : BOOL;
    Retracted : BOOL;
    b : INT;
    k : INT;
    a : INT;
    Base : INT;
    Cleared : INT;
    Fired : INT;
    Cut : BOOL;
    Status : WORD;
END_VAR

(* 1. clock, echoes, timings *)
NowUs := F_PlcClockUs(PlatformSource := PlatformClockSource);
PlcClockUs := NowUs;
IF ClockEchoRequest <> ClockEchoReply THEN
    ClockEchoReply := ClockEchoRequest;
    ClockEchoUs := NowUs;
END_IF;
SessionEcho := GatewaySession;
FOR b := 0 TO ListCount - 1 DO
    LeadTimeAppliedUs[b] := LIMIT(0, LeadTimeUs[b], MaxLeadTimeUs);
    Timing[b].LeadUs := DINT_TO_LINT(LeadTimeAppliedUs[b]);
END_FOR;
FOR b := 0 TO 1 DO
    Timing[b].ExtendUs := F_ClampMsToUs(RawMs := CylExtendMs[b], DefaultMs := CylExtendDefaultMs,
        MinMs := CylExtendMinMs, MaxMs := CylExtendMaxMs);
    Timing[b].RecoverUs := F_ClampMsToUs(RawMs := CylRetractMs[b], DefaultMs := CylRetractDefaultMs,
        MinMs := CylRetractMinMs, MaxMs := CylRetractMaxMs);
END_FOR;
Timing[2].ExtendUs := 0;
Timing[2].RecoverUs := F_ClampMsToUs(RawMs := NozzleMinOffMs, DefaultMs := NozzleMinOffDefaultMs,
    MinMs := NozzleMinOffMinMs, MaxMs := NozzleMinOffMaxMs);
SensorTimeoutUs := INT_TO_LINT(CylSensorTimeoutMs) * 1000;

(* 2. on-time guard on the outputs the previous scan published, watchdog, actuator sequencing *)
FOR k := 0 TO 2 * LanesPerRank - 1 DO
    ValveState[k] := CylinderValve[k];
END_FOR;
FOR k := 0 TO LanesPerRank - 1 DO
    ValveState[2 * LanesPerRank + k] := NozzleValve[k];
END_FOR;
Guard(Valve := ValveState, NowUs := NowUs, PublishedUs := PreviousScanUs,
    CylMaxOnUs := INT_TO_LINT(CylMaxOnMs) * 1000, NozzleMaxOnUs := INT_TO_LINT(NozzleMaxOnMs) * 1000,
    FirstNozzle := 2 * LanesPerRank);
PreviousScanUs := NowUs;
Heartbeat(Value := HeartbeatIn, NowUs := NowUs, TimeoutUs := INT_TO_LINT(WatchdogTimeoutMs) * 1000);
SensorFault := FALSE;
FOR b := 0 TO ListCount - 1 DO
    FOR k := 0 TO LanesPerRank - 1 DO
        IF b < 2 THEN
            a := b * LanesPerRank + k;
            Banks[b].Act[k].UseSensor := (SHR(CylSensorMask, a) AND 16#00000001) <> 0;
            Retracted := CylRetracted[a];
        ELSE
            Banks[b].Act[k].UseSensor := FALSE;
            Retracted := FALSE;
        END_IF;
        IF Banks[b].Act[k].Phase <> ACT_READY THEN     (* a READY actuator has nothing to advance *)
            IF F_ActuatorStep(Banks := Banks, BankIndex := b, Lane := k, NowUs := NowUs,
                    Retracted := Retracted, SensorTimeoutUs := SensorTimeoutUs) THEN
                SensorFault := TRUE;
            END_IF;
        END_IF;
    END_FOR;
END_FOR;

(* 3. modes and faults *)
ModeManager(CommandWord := CommandWord, EStopOk := EStopOk, MachineEnable := MachineEnable,
    HeartbeatOk := Heartbeat.Ok, ClockSyncOk := ClockSyncValid = 1, MaxOnTrip := Guard.Tripped,
    SensorFault := SensorFault, NowUs := NowUs, BitAckFault := CommandBitAckFault,
    BitAuto := CommandBitAuto, BitManual := CommandBitManual, BitSafe := CommandBitSafe);
IsAuto := ModeManager.ModeNow = MODE_AUTO;
OutputsEnabled := ModeManager.ModeNow <> MODE_SAFE;
IF NOT OutputsEnabled THEN
    FOR b := 0 TO ListCount - 1 DO
        IF Lists[b].PendingCount > 0 THEN
            Cleared := F_ListClear(Lists := Lists, Outcomes := Outcomes, OutcomeLog := OutcomeLog,
                ListIndex := b, NowUs := NowUs, Capacity := ListCapacity, RingSize := RecentIdCount,
                OutcomeSize := OutcomeRingSize, OutcomeHeaderWords := OutcomeHeaderWords,
                OutcomeEntryWords := OutcomeEntryWords);
        END_IF;
        FOR k := 0 TO LanesPerRank - 1 DO
            Cut := F_ActuatorOff(Banks := Banks, BankIndex := b, Lane := k, NowUs := NowUs, SensorTimeoutUs := SensorTimeoutUs);
        END_FOR;
    END_FOR;
END_IF;

(* 4. mailbox, firing *)
Mailbox(Request := MbxRequest, Result := MbxResult, Lists := Lists, Banks := Banks,
    Timing := Timing, NowUs := NowUs, IsAuto := IsAuto, ListCount := ListCount,
    ListCapacity := ListCapacity, RecentIdCount := RecentIdCount, LanesPerRank := LanesPerRank,
    MbxMaxRecords := MbxMaxRecords, MbxHeaderWords := MbxHeaderWords,
    MbxRecordWords := MbxRecordWords, MbxOpAdd := MbxOpAdd, MbxOpUpdate := MbxOpUpdate,
    MbxOpCancel := MbxOpCancel, SprayMaxMs := SprayMaxMs, MaxAheadUs := MaxAheadUs);
FOR b := 0 TO ListCount - 1 DO
    Fired := F_ListFire(Lists := Lists, Banks := Banks, Outcomes := Outcomes,
        OutcomeLog := OutcomeLog, ListIndex := b, NowUs := NowUs,
        LeadUs := Timing[b].LeadUs, ToleranceUs := FireToleranceUs, Enabled := IsAuto,
        IsSpray := b = ListCount - 1, CylExtendUs := Timing[b].ExtendUs,
        CylRetractUs := Timing[b].RecoverUs, NozzleMinOffUs := Timing[b].RecoverUs,
        Capacity := ListCapacity, RingSize := RecentIdCount, OutcomeSize := OutcomeRingSize,
        OutcomeHeaderWords := OutcomeHeaderWords, OutcomeEntryWords := OutcomeEntryWords);
END_FOR;
IF OutcomeLog.Total <> PublishedTotal THEN
    OutcomeRing := Outcomes;
    PublishedTotal := OutcomeLog.Total;
END_IF;
AnyPending := Lists[0].PendingCount > 0 OR Lists[1].PendingCount > 0 OR Lists[2].PendingCount > 0;

(* 5. manual checks *)
Manual(Request := ManualRequest, Result := ManualResult, Banks := Banks, Timing := Timing,
    NowUs := NowUs, IsManual := ModeManager.ModeNow = MODE_MANUAL, MachineStopped := MachineStopped,
    AnyPending := AnyPending, SensorTimeoutUs := SensorTimeoutUs, LanesPerRank := LanesPerRank,
    ManualMaxPulseMs := ManualMaxPulseMs, ManualKindCylinder := ManualKindCylinder,
    ManualKindNozzle := ManualKindNozzle, ManualKindRank := ManualKindRank);

(* 6. outputs, on-time guard, diagnostics *)
FOR k := 0 TO LanesPerRank - 1 DO
    CylinderValve[k] := OutputsEnabled AND Banks[ListIndexFrontStamp].Act[k].ValveOn;
    CylinderValve[LanesPerRank + k] := OutputsEnabled AND Banks[ListIndexRearStamp].Act[k].ValveOn;
    NozzleValve[k] := OutputsEnabled AND Banks[ListIndexSpray].Act[k].ValveOn;
END_FOR;
Mode := F_ModeCode(Value := ModeManager.ModeNow);
FaultCode := F_FaultCode(Value := ModeManager.Fault);
LastFault := F_FaultCode(Value := ModeManager.LastFault);
LastFaultUs := ModeManager.LastFaultUs;
FaultCount := ModeManager.FaultCount;
FOR b := 0 TO ListCount - 1 DO
    Base := b * CountersPerList;
    ListCounters[Base] := Lists[b].Accepted;
    ListCounters[Base + 1] := Lists[b].Updated;
    ListCounters[Base + 2] := Lists[b].Cancelled;
    ListCounters[Base + 3] := Lists[b].Fired;
    ListCounters[Base + 4] := Lists[b].Missed;
    ListCounters[Base + 5] := Lists[b].Late;
    ListCounters[Base + 6] := Lists[b].Rejected;
    PendingCount[b] := INT_TO_WORD(Lists[b].PendingCount);
    LastFireId[b] := Lists[b].LastFiredId;
    LastFireUs[b] := Lists[b].LastFiredUs;
    FOR k := 0 TO LanesPerRank - 1 DO
        ShotCount[b * LanesPerRank + k] := Banks[b].Act[k].Shots;
    END_FOR;
END_FOR;
Status := 0;
IF ModeManager.ModeNow = MODE_AUTO THEN Status := Status OR StatusBitAuto; END_IF;
IF ModeManager.ModeNow = MODE_MANUAL THEN Status := Status OR StatusBitManual; END_IF;
IF ModeManager.ModeNow = MODE_SAFE THEN Status := Status OR StatusBitSafe; END_IF;
IF ModeManager.Fault <> FLT_NONE THEN Status := Status OR StatusBitFaultLatched; END_IF;
IF NOT EStopOk THEN Status := Status OR StatusBitEstopActive; END_IF;
IF MachineEnable THEN Status := Status OR StatusBitMachineEnabled; END_IF;
IF MachineStopped THEN Status := Status OR StatusBitMachineStopped; END_IF;
IF Heartbeat.Ok THEN Status := Status OR StatusBitHeartbeatOk; END_IF;
IF ClockSyncValid = 1 THEN Status := Status OR StatusBitClockSyncValid; END_IF;
StatusWord := Status;
ScanTimeUs := LINT_TO_DINT(F_PlcClockUs(PlatformSource := PlatformClockSource) - NowUs);
END_PROGRAM
