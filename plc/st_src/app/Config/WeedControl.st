(* WeedControl: the configuration of the weed-control PLC: one resource, one cyclic task, the
   program instance Main, and every global of the application.
   MatIEC (OpenPLC) accepts globals only inside a CONFIGURATION or RESOURCE, so the global variable
   lists of the application live here, in five commented sections that map one to one onto CODESYS
   / TwinCAT GVLs (docs/plc-application.md):
     GVL_Param    tunable limits (CONSTANT), with the cost of each limit;
     GVL_Io       physical inputs and outputs (%IX, %QX);
     GVL_Gateway  registers written by the gateway (%MW, %MD);
     GVL_Platform the raw time source the platform adapter provides;
     GVL_Status   registers the PLC publishes (%QW, %MD, %ML).
   The Modbus map is these located variables; docs/register-map.md is generated from them
   (python -m plc.regmap) and docs/plc-interface.md defines their meaning. *)
CONFIGURATION WeedControl

    (* ===================== GVL_Param ===================== *)
    VAR_GLOBAL CONSTANT
        TaskInterval : TIME := T#1ms;       (* cycle of MainTask. A target fires in the first scan at or after its trigger time: up to one interval late; halving it doubles the CPU load *)
        TaskIntervalUs : LINT := 1000;      (* the same in microseconds (test_params.py checks they agree) *)
        ListCount : INT := 3;               (* front stamp rank, rear stamp rank, sprayers *)
        LanesPerRank : INT := 9;            (* actuators per list; ARRAY bounds of ST_Bank *)
        ListCapacity : INT := 64;           (* slots per list (ST_TargetList.Slot bound + 1). About 1.3 s of targets at 0.5 m/s with a weed every 10 mm in each lane. Memory ~24 B per slot; ADD/UPDATE/CANCEL search O(capacity) per record; a scan with nothing due costs O(1) *)
        RecentIdCount : INT := 128;         (* ids remembered per list after firing, missing or cancelling (ST_TargetList.Recent bound + 1): a retry older than 128 finished targets of its list could be accepted again. Each ADD scans the ring: O(ring) per record *)
        MbxMaxRecords : INT := 12;          (* records per batch: 2 + 12 * 10 = 122 registers, one FC16 write (limit 123) *)
        MbxHeaderWords : INT := 2;          (* sequence, count *)
        MbxRecordWords : INT := 10;         (* op, list, id(2), fire time(4), lane, duration *)
        MbxOpAdd : WORD := 1;
        MbxOpUpdate : WORD := 2;
        MbxOpCancel : WORD := 3;
        MaxLeadTimeUs : DINT := 100000;     (* lead time per list clamped to [0, 100 ms]: valve and cylinder latencies are tens of ms; a larger lead only hides a wrong calibration *)
        FireToleranceUs : LINT := 3000;     (* a due target whose actuator is not READY within 3 ms (3 scans) after its trigger is MISSED: at 0.2 m/s 3 ms is 0.6 mm; larger tolerates more jitter but places shots later *)
        MaxAheadUs : LINT := 30000000;      (* triggers more than 30 s ahead are INVALID: a target is planned ~1 s ahead; anything farther is a clock error *)
        CylExtendDefaultMs : INT := 40;     (* extend (valve on) time when CylExtendMs = 0: the paper's ~40 ms stamping time *)
        CylExtendMinMs : INT := 5;
        CylExtendMaxMs : INT := 150;        (* must stay below CylMaxOnMs *)
        CylRetractDefaultMs : INT := 40;    (* retract wait when CylRetractMs = 0 *)
        CylRetractMinMs : INT := 5;
        CylRetractMaxMs : INT := 300;       (* a longer wait only lowers the shot rate *)
        CylSensorTimeoutMs : INT := 250;    (* with a retracted sensor configured: not retracted 250 ms after the valve went off -> FLT_SENSOR_TIMEOUT *)
        CylMaxOnMs : INT := 200;            (* hard limit of a cylinder valve on-time (guard): a bolt held down is dragged through the crop *)
        NozzleMinOffDefaultMs : INT := 20;  (* minimum off time between two shots of a nozzle when NozzleMinOffMs = 0 *)
        NozzleMinOffMinMs : INT := 5;
        NozzleMinOffMaxMs : INT := 500;
        SprayMaxMs : INT := 250;            (* longest spray a target may ask for (INVALID above); must stay below NozzleMaxOnMs *)
        NozzleMaxOnMs : INT := 300;         (* hard limit of a nozzle valve on-time (guard): herbicide on crop *)
        ManualMaxPulseMs : INT := 150;      (* manual pulses are clamped to this; below both on-time limits *)
        WatchdogTimeoutMs : INT := 500;     (* HeartbeatIn unchanged this long -> FLT_HEARTBEAT (gateway increments it at least every 100 ms) *)
        ManualKindCylinder : WORD := 1;     (* ManualRequest[1] kinds *)
        ManualKindNozzle : WORD := 2;
        ManualKindRank : WORD := 3;
        CountersPerList : INT := 7;         (* ListCounters: accepted, updated, cancelled, fired, missed, late, rejected *)
        OutcomeRingSize : INT := 15;        (* entries of OutcomeRing, the last outcomes (fired, missed, cleared) by target id: 3 + 15 * 8 = 123 registers, one FC3 read (limit 125), so the gateway always reads a consistent ring. At the gateway's 100 ms status period it carries 150 outcomes/s; beyond that the gateway loses some (it counts them; the PLC's ListCounters stay exact); a SAFE clear of more than 15 targets always overflows it. Each outcome costs one entry (11 word writes) in its scan; a scan without one costs nothing *)
        OutcomeHeaderWords : INT := 3;      (* outcomes since start (UDINT, 2 words), entry written next *)
        OutcomeEntryWords : INT := 8;       (* outcome, list, id (2), PLC time us (4) *)
        ListIndexFrontStamp : INT := 0;     (* list indices: record word 1, Lists[] / Banks[], OutcomeRing entries *)
        ListIndexRearStamp : INT := 1;
        ListIndexSpray : INT := 2;
        CommandBitAckFault : WORD := 16#0001;   (* CommandWord bits; each acts on its rising edge *)
        CommandBitAuto : WORD := 16#0002;
        CommandBitManual : WORD := 16#0004;
        CommandBitSafe : WORD := 16#0008;       (* operator stop: SAFE without a fault *)
        StatusBitAuto : WORD := 16#0001;        (* StatusWord bits *)
        StatusBitManual : WORD := 16#0002;
        StatusBitSafe : WORD := 16#0004;
        StatusBitFaultLatched : WORD := 16#0008;
        StatusBitEstopActive : WORD := 16#0010;
        StatusBitMachineEnabled : WORD := 16#0020;
        StatusBitMachineStopped : WORD := 16#0040;
        StatusBitHeartbeatOk : WORD := 16#0080;
        StatusBitClockSyncValid : WORD := 16#0100;
    END_VAR

    (* ===================== GVL_Io ===================== *)
    VAR_GLOBAL
        EStopOk AT %IX0.0 : BOOL;           (* E-stop chain closed (normally closed contact: TRUE = not pressed) *)
        MachineEnable AT %IX0.1 : BOOL;     (* machine enable from the vehicle / air and valve power *)
        MachineStopped AT %IX0.2 : BOOL;    (* vehicle at standstill (interlock of manual checks) *)
        CylRetracted AT %IX1.0 : T_CylinderBits;   (* retracted end-position sensors, cylinders 0..17, used where CylSensorMask says so *)
        CylinderValve AT %QX0.0 : T_CylinderBits;  (* 5/2 valves: TRUE extends, FALSE retracts; front rank 0..8, rear rank 9..17 *)
        NozzleValve AT %QX3.0 : T_NozzleBits;     (* nozzle magnetic valves, lanes 0..8 *)
    END_VAR

    (* ===================== GVL_Gateway ===================== *)
    VAR_GLOBAL
        MbxRequest AT %MW0 : T_MbxRequest;      (* target batch: [0] sequence, [1] count, 12 records of 10 words from [2] *)
        HeartbeatIn AT %MW128 : WORD;       (* incremented by the gateway at least every 100 ms *)
        ClockSyncValid AT %MW129 : WORD;    (* 1 while clock sync is good enough to fire *)
        GatewaySession AT %MW130 : WORD;    (* echoed in SessionEcho *)
        ClockEchoRequest AT %MW131 : WORD;  (* clock-sync token *)
        CommandWord AT %MW132 : WORD;       (* bit 0 ack, 1 AUTO, 2 MANUAL, 3 SAFE (edges) *)
        ManualRequest AT %MW136 : T_ManualRequest;   (* [0] id, [1] kind, [2] index, [3] pulse ms *)
        CylExtendMs AT %MW140 : T_RankWords;     (* extend time per rank (front, rear), ms; 0 = CylExtendDefaultMs *)
        CylRetractMs AT %MW142 : T_RankWords;    (* retract wait per rank, ms; 0 = CylRetractDefaultMs *)
        NozzleMinOffMs AT %MW144 : WORD;    (* nozzle minimum off time, ms; 0 = NozzleMinOffDefaultMs *)
        LeadTimeUs AT %MD0 : T_ListDints;        (* lead time per list, us, clamped to [0, MaxLeadTimeUs] *)
        CylSensorMask AT %MD4 : DWORD;      (* bit i: cylinder i waits for its retracted sensor instead of the retract time *)
    END_VAR

    (* ===================== GVL_Platform ===================== *)
    VAR_GLOBAL
        PlatformClockSource : LINT;         (* raw time source, written each scan by the platform adapter's PRG_Platform (OpenPLC: its cycle counter), read by F_PlcClockUs *)
    END_VAR

    (* ===================== GVL_Status ===================== *)
    VAR_GLOBAL
        MbxResult AT %QW0 : T_MbxResult;        (* [0] last sequence applied, [1] its count, [2..13] result per record *)
        SessionEcho AT %QW16 : WORD;        (* copy of GatewaySession: 0 after a PLC restart *)
        ClockEchoReply AT %QW17 : WORD;     (* copy of ClockEchoRequest, written in the scan that latched ClockEchoUs *)
        StatusWord AT %QW18 : WORD;         (* bit 0 AUTO, 1 MANUAL, 2 SAFE, 3 fault, 4 E-stop active, 5 enabled, 6 stopped, 7 heartbeat ok, 8 clock sync valid *)
        Mode AT %QW19 : WORD;               (* 0 SAFE, 1 AUTO, 2 MANUAL *)
        FaultCode AT %QW20 : WORD;          (* latched fault, E_Fault code *)
        LastFault AT %QW21 : WORD;          (* last fault latched, kept after acknowledge *)
        ManualResult AT %QW22 : T_ManualResult;    (* [0] request id, [1] E_ManualResult code *)
        PendingCount AT %QW24 : T_ListWords;     (* pending targets per list *)
        OutcomeRing AT %QW32 : T_OutcomeRing;    (* [0..1] outcomes since start (UDINT), [2] entry written next, then 15 entries of 8 words from [3]: outcome (E_TargetOutcome), list, id (2), PLC time us (4) *)
        ScanTimeUs AT %MD16 : DINT;         (* PLC clock at the end minus at the start of the last scan *)
        ListCounters AT %MD20 : T_ListCounters;    (* 7 per list: accepted, updated, cancelled, fired, missed, late, rejected *)
        ShotCount AT %MD48 : T_ShotCounts;       (* shots per actuator: cylinders 0..17, nozzles 18..26 *)
        LastFireId AT %MD80 : T_ListUdints;      (* id of the last target fired, per list *)
        LeadTimeAppliedUs AT %MD84 : T_ListDints;(* lead time in use after clamping, per list *)
        FaultCount AT %MD88 : DINT;         (* faults latched since start *)
        ClockEchoUs AT %ML0 : LINT;         (* PLC clock of the scan that copied ClockEchoRequest *)
        PlcClockUs AT %ML1 : LINT;          (* PLC clock at the start of the current scan *)
        LastFireUs AT %ML4 : T_ListLints;        (* actual firing time (PLC clock) of LastFireId, per list *)
        LastFaultUs AT %ML8 : LINT;         (* PLC clock when LastFault was latched *)
    END_VAR

    RESOURCE WeedResource ON PLC
        TASK MainTask(INTERVAL := T#1ms, PRIORITY := 1);
        PROGRAM Platform WITH MainTask : PRG_Platform;  (* platform adapter: latches the raw time source; runs before Main *)
        PROGRAM Main WITH MainTask : PRG_Main;
    END_RESOURCE
END_CONFIGURATION
