(* F_ApplyRecord: applies one mailbox record (ADD, UPDATE or CANCEL) to one target list and
   returns its result; the caller counts it (F_CountResult).
   ADD:    INVALID (id 0, lane, duration, beyond MaxAheadUs), NOT_AUTO, DUPLICATE (id recently
           fired/missed/cancelled, or pending with the same content), INVALID (pending with other
           content), LATE (trigger = FireUs - LeadUs before NowUs), BUSY (overlaps the busy window
           of the lane's actuator or of another pending target of the lane), FULL, else ACCEPTED.
   UPDATE: unknown id -> DUPLICATE when recent, else INVALID; then the ADD checks -> UPDATED.
           A rejected update leaves the pending target as it was.
   CANCEL: pending -> CANCELLED (id remembered); recent -> DUPLICATE; else INVALID. Any mode. *)
FUNCTION F_ApplyRecord : E_TargetResult
VAR_IN_OUT
    Lists : T_Lists;
    Banks : T_Banks;     (* Banks[ListIndex]: the actuators of that list *)
END_VAR
VAR_INPUT
    ListIndex : INT;    (* 0 front, 1 rear, 2 spray *)
    Op : E_MbxOp;
    Id : UDINT;
    FireUs : LINT;          (* fire time on the PLC clock *)
    Lane : INT;
    DurationMs : INT;       (* nozzles only *)
    NowUs : LINT;           (* PLC clock of this scan *)
    LeadUs : LINT;          (* clamped lead time of this list *)
    IsAuto : BOOL;
    IsSpray : BOOL;         (* list 2: nozzles *)
    CylExtendUs : LINT;
    CylRetractUs : LINT;
    NozzleMinOffUs : LINT;
    Capacity : INT;         (* ListCapacity *)
    RingSize : INT;         (* RecentIdCount *)
    Lanes : INT;            (* LanesPerRank *)
    SprayMaxMs : INT;       (* longest spray a target may ask for *)
    MaxAheadUs : LINT;      (* farthest trigger time accepted *)
END_VAR
VAR
    SlotIndex : INT;
    Duration : INT;
    TriggerUs : LINT;
    OccUs : LINT;
    Busy : BOOL;
    Removed : BOOL;
    Conflict : BOOL;        (* ADD: F_ListScanAdd's lane conflict *)
    FreeSlot : INT;         (* ADD: F_ListScanAdd's free slot *)
    OldFireUs : LINT;       (* UPDATE: the fire time it replaces *)
END_VAR
IF IsSpray THEN
    Duration := DurationMs;
ELSE
    Duration := 0;          (* cylinders: the extend time is the PLC's *)
END_IF;
TriggerUs := FireUs - LeadUs;

IF Op = MBX_BAD OR Id = 0 THEN
    F_ApplyRecord := TR_INVALID;
    RETURN;
END_IF;

OccUs := F_OccupancyUs(IsSpray := IsSpray, DurationMs := Duration, CylExtendUs := CylExtendUs,
    CylRetractUs := CylRetractUs, NozzleMinOffUs := NozzleMinOffUs);
IF Op = MBX_ADD THEN
    (* one pass: the id, the lane's conflicts and a free slot; the checks below use them in the
       same order as before (id, recent ids, validity, mode, time, busy, full) *)
    SlotIndex := F_ListScanAdd(Lists := Lists, ListIndex := ListIndex, Id := Id, Capacity := Capacity,
        Lane := Lane, FireUs := FireUs, OccupancyUs := OccUs, IsSpray := IsSpray,
        CylExtendUs := CylExtendUs, CylRetractUs := CylRetractUs, NozzleMinOffUs := NozzleMinOffUs,
        Conflict => Conflict, FreeSlot => FreeSlot);
ELSE
    SlotIndex := F_ListFindId(Lists := Lists, ListIndex := ListIndex, Id := Id, Capacity := Capacity);
END_IF;

IF Op = MBX_CANCEL THEN
    IF SlotIndex >= 0 THEN
        Removed := F_ListRemove(Lists := Lists, ListIndex := ListIndex, SlotIndex := SlotIndex, RingSize := RingSize);
        IF Lists[ListIndex].Slot[SlotIndex].FireUs <= Lists[ListIndex].NextFireUs THEN
            (* it was the next due: the list's next fire time is searched again (else unchanged) *)
            Lists[ListIndex].NextFireUs := F_ListNextFire(Lists := Lists, ListIndex := ListIndex, Capacity := Capacity);
        END_IF;
        F_ApplyRecord := TR_CANCELLED;
    ELSIF F_RecentContains(Lists := Lists, ListIndex := ListIndex, Id := Id, RingSize := RingSize) THEN
        F_ApplyRecord := TR_DUPLICATE;
    ELSE
        F_ApplyRecord := TR_INVALID;
    END_IF;
    RETURN;
END_IF;

(* ADD and UPDATE *)
IF Op = MBX_UPDATE AND SlotIndex < 0 THEN
    IF F_RecentContains(Lists := Lists, ListIndex := ListIndex, Id := Id, RingSize := RingSize) THEN
        F_ApplyRecord := TR_DUPLICATE;
    ELSE
        F_ApplyRecord := TR_INVALID;
    END_IF;
    RETURN;
END_IF;
IF Lane < 0 OR Lane >= Lanes OR (IsSpray AND (Duration < 1 OR Duration > SprayMaxMs)) THEN
    F_ApplyRecord := TR_INVALID;
    RETURN;
END_IF;
IF NOT IsAuto THEN
    F_ApplyRecord := TR_NOT_AUTO;
    RETURN;
END_IF;
IF Op = MBX_ADD THEN
    IF SlotIndex >= 0 THEN
        IF Lists[ListIndex].Slot[SlotIndex].FireUs = FireUs AND Lists[ListIndex].Slot[SlotIndex].Lane = Lane
                AND Lists[ListIndex].Slot[SlotIndex].DurationMs = Duration THEN
            F_ApplyRecord := TR_DUPLICATE;
        ELSE
            F_ApplyRecord := TR_INVALID;
        END_IF;
        RETURN;
    END_IF;
    IF F_RecentContains(Lists := Lists, ListIndex := ListIndex, Id := Id, RingSize := RingSize) THEN
        F_ApplyRecord := TR_DUPLICATE;
        RETURN;
    END_IF;
END_IF;
IF TriggerUs < NowUs THEN
    F_ApplyRecord := TR_LATE;
    RETURN;
END_IF;
IF TriggerUs > NowUs + MaxAheadUs THEN
    F_ApplyRecord := TR_INVALID;
    RETURN;
END_IF;

Busy := Banks[ListIndex].Act[Lane].Phase <> ACT_READY AND TriggerUs < Banks[ListIndex].Act[Lane].BusyUntilUs;
IF NOT Busy AND Op = MBX_ADD THEN
    Busy := Conflict;
ELSIF NOT Busy THEN
    Busy := F_ListConflict(Lists := Lists, ListIndex := ListIndex, Capacity := Capacity, Lane := Lane, FireUs := FireUs,
        OccupancyUs := OccUs, IsSpray := IsSpray, CylExtendUs := CylExtendUs,
        CylRetractUs := CylRetractUs, NozzleMinOffUs := NozzleMinOffUs, ExcludeSlot := SlotIndex);
END_IF;
IF Busy THEN
    F_ApplyRecord := TR_BUSY;
    RETURN;
END_IF;

IF Op = MBX_UPDATE THEN
    OldFireUs := Lists[ListIndex].Slot[SlotIndex].FireUs;
    Lists[ListIndex].Slot[SlotIndex].FireUs := FireUs;
    Lists[ListIndex].Slot[SlotIndex].Lane := Lane;
    Lists[ListIndex].Slot[SlotIndex].DurationMs := Duration;
    IF FireUs <= Lists[ListIndex].NextFireUs THEN
        Lists[ListIndex].NextFireUs := FireUs;      (* the new next due *)
    ELSIF OldFireUs <= Lists[ListIndex].NextFireUs THEN
        (* it was the next due and moved later: search again (else unchanged) *)
        Lists[ListIndex].NextFireUs := F_ListNextFire(Lists := Lists, ListIndex := ListIndex, Capacity := Capacity);
    END_IF;
    F_ApplyRecord := TR_UPDATED;
    RETURN;
END_IF;

SlotIndex := FreeSlot;
IF SlotIndex < 0 THEN
    F_ApplyRecord := TR_FULL;
    RETURN;
END_IF;
Lists[ListIndex].Slot[SlotIndex].Id := Id;
Lists[ListIndex].Slot[SlotIndex].FireUs := FireUs;
Lists[ListIndex].Slot[SlotIndex].Lane := Lane;
Lists[ListIndex].Slot[SlotIndex].DurationMs := Duration;
Lists[ListIndex].Slot[SlotIndex].State := TS_PENDING;
Lists[ListIndex].PendingCount := Lists[ListIndex].PendingCount + 1;
IF FireUs < Lists[ListIndex].NextFireUs THEN
    Lists[ListIndex].NextFireUs := FireUs;
END_IF;
F_ApplyRecord := TR_ACCEPTED;
END_FUNCTION
