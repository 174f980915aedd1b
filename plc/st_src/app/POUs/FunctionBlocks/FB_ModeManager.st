(* FB_ModeManager: the AUTO / MANUAL / SAFE state machine and the fault latch.
   Inputs:  CommandWord (bits BitAckFault, BitAuto, BitManual, BitSafe; rising edges act),
            EStopOk, MachineEnable, HeartbeatOk, ClockSyncOk (conditions), MaxOnTrip (a valve
            exceeded its on-time this scan), SensorFault (a retracted sensor timed out), NowUs.
   Outputs: ModeNow, Fault (latched, FLT_NONE when clear), LastFault / LastFaultUs (kept after
            acknowledge), FaultCount, EnteredSafe (TRUE in the scan that entered SAFE).
   Faults:  in AUTO or MANUAL, E-stop, machine enable or heartbeat lost, and in AUTO clock sync
            invalid, put the PLC in SAFE; MaxOnTrip and SensorFault do in any mode. The first cause
            is latched; an acknowledge clears it only when that cause is gone. AUTO is entered from
            SAFE or MANUAL only with no fault latched and every condition good; MANUAL likewise
            without the clock-sync condition. *)
FUNCTION_BLOCK FB_ModeManager
VAR_INPUT
    CommandWord : WORD;
    EStopOk : BOOL;
    MachineEnable : BOOL;
    HeartbeatOk : BOOL;
    ClockSyncOk : BOOL;
    MaxOnTrip : BOOL;
    SensorFault : BOOL;
    NowUs : LINT;
    BitAckFault : WORD;     (* the CommandWord bits, GVL_Param CommandBitAckFault .. CommandBitSafe *)
    BitAuto : WORD;
    BitManual : WORD;
    BitSafe : WORD;
END_VAR
VAR_OUTPUT
    ModeNow : E_Mode := MODE_SAFE;
    Fault : E_Fault := FLT_NONE;
    LastFault : E_Fault := FLT_NONE;
    LastFaultUs : LINT := 0;
    FaultCount : DINT := 0;
    EnteredSafe : BOOL := FALSE;
END_VAR
VAR
    LastCommand : WORD := 0;
    Rising : WORD;
    AckEdge : BOOL;
    AutoEdge : BOOL;
    ManualEdge : BOOL;
    SafeEdge : BOOL;
    Cause : E_Fault;
    CauseGone : BOOL;
    CanRun : BOOL;          (* conditions common to AUTO and MANUAL *)
END_VAR
Rising := CommandWord AND NOT LastCommand;
LastCommand := CommandWord;
AckEdge := (Rising AND BitAckFault) <> 0;
AutoEdge := (Rising AND BitAuto) <> 0;
ManualEdge := (Rising AND BitManual) <> 0;
SafeEdge := (Rising AND BitSafe) <> 0;
EnteredSafe := FALSE;

(* 1. faults *)
Cause := FLT_NONE;
IF MaxOnTrip THEN
    Cause := FLT_MAX_ON_TIME;
ELSIF SensorFault THEN
    Cause := FLT_SENSOR_TIMEOUT;
ELSIF ModeNow <> MODE_SAFE THEN
    IF NOT EStopOk THEN
        Cause := FLT_ESTOP;
    ELSIF NOT MachineEnable THEN
        Cause := FLT_MACHINE_DISABLED;
    ELSIF NOT HeartbeatOk THEN
        Cause := FLT_HEARTBEAT;
    ELSIF ModeNow = MODE_AUTO AND NOT ClockSyncOk THEN
        Cause := FLT_CLOCK_SYNC;
    END_IF;
END_IF;
IF Cause <> FLT_NONE THEN
    IF Fault = FLT_NONE THEN
        Fault := Cause;
        LastFault := Cause;
        LastFaultUs := NowUs;
        FaultCount := FaultCount + 1;
    END_IF;
    IF ModeNow <> MODE_SAFE THEN
        ModeNow := MODE_SAFE;
        EnteredSafe := TRUE;
    END_IF;
END_IF;

(* 2. acknowledge: only once the latched cause is gone *)
IF AckEdge AND Fault <> FLT_NONE THEN
    CASE Fault OF
        FLT_ESTOP: CauseGone := EStopOk;
        FLT_MACHINE_DISABLED: CauseGone := MachineEnable;
        FLT_HEARTBEAT: CauseGone := HeartbeatOk;
        FLT_CLOCK_SYNC: CauseGone := ClockSyncOk;
        FLT_MAX_ON_TIME: CauseGone := NOT MaxOnTrip;
        FLT_SENSOR_TIMEOUT: CauseGone := NOT SensorFault;
    ELSE
        CauseGone := TRUE;
    END_CASE;
    IF CauseGone THEN
        Fault := FLT_NONE;
    END_IF;
END_IF;

(* 3. mode requests *)
CanRun := Fault = FLT_NONE AND EStopOk AND MachineEnable AND HeartbeatOk;
CASE ModeNow OF
    MODE_SAFE:
        IF AutoEdge AND CanRun AND ClockSyncOk THEN
            ModeNow := MODE_AUTO;
        ELSIF ManualEdge AND CanRun THEN
            ModeNow := MODE_MANUAL;
        END_IF;
    MODE_AUTO:
        IF SafeEdge THEN
            ModeNow := MODE_SAFE;
            EnteredSafe := TRUE;
        ELSIF ManualEdge THEN
            ModeNow := MODE_MANUAL;
        END_IF;
    MODE_MANUAL:
        IF SafeEdge THEN
            ModeNow := MODE_SAFE;
            EnteredSafe := TRUE;
        ELSIF AutoEdge AND CanRun AND ClockSyncOk THEN
            ModeNow := MODE_AUTO;
        END_IF;
END_CASE;
END_FUNCTION_BLOCK
