(* F_OutcomeAppend: records that a target left its list by firing, by MISSED or by a clear, in the
   outcome ring the gateway reads (OutcomeRing), so the PC learns each target's outcome by id.
   The entry State.Next is overwritten (the oldest once the ring is full), then the header is
   published. All words high word first (OpenPLC order):
     header  [0..1] outcomes since start (UDINT, wraps to 0), [2] entry written next;
     entry e at HeaderWords + e * EntryWords: [0] outcome (F_TargetOutcomeCode), [1] list,
             [2..3] target id, [4..7] PLC clock of the event in us (LINT).
   The gateway takes the entries that are new since its last read by the count (and counts the
   ones it lost when more than RingSize arrived in between).
   Returns the count of outcomes since start including this one. Constant cost: 11 word writes. *)
FUNCTION F_OutcomeAppend : UDINT
VAR_IN_OUT
    Ring : T_OutcomeRing;
    State : ST_OutcomeLog;
END_VAR
VAR_INPUT
    Outcome : E_TargetOutcome;
    ListIndex : INT;        (* 0 front, 1 rear, 2 spray *)
    Id : UDINT;
    EventUs : LINT;         (* PLC clock of the scan in which the target left its list *)
    RingSize : INT;         (* OutcomeRingSize *)
    HeaderWords : INT;      (* OutcomeHeaderWords *)
    EntryWords : INT;       (* OutcomeEntryWords *)
END_VAR
VAR
    Base : INT;
    IdBits : DWORD;
    TimeBits : LWORD;
    CountBits : DWORD;
END_VAR
Base := HeaderWords + State.Next * EntryWords;
IdBits := UDINT_TO_DWORD(Id);
TimeBits := LINT_TO_LWORD(EventUs);
Ring[Base] := F_TargetOutcomeCode(Value := Outcome);
Ring[Base + 1] := INT_TO_WORD(ListIndex);
Ring[Base + 2] := DWORD_TO_WORD(SHR(IdBits, 16));
Ring[Base + 3] := DWORD_TO_WORD(IdBits);
Ring[Base + 4] := LWORD_TO_WORD(SHR(TimeBits, 48));
Ring[Base + 5] := LWORD_TO_WORD(SHR(TimeBits, 32));
Ring[Base + 6] := LWORD_TO_WORD(SHR(TimeBits, 16));
Ring[Base + 7] := LWORD_TO_WORD(TimeBits);
State.Total := State.Total + 1;
State.Next := State.Next + 1;
IF State.Next >= RingSize THEN
    State.Next := 0;
END_IF;
CountBits := UDINT_TO_DWORD(State.Total);
Ring[0] := DWORD_TO_WORD(SHR(CountBits, 16));
Ring[1] := DWORD_TO_WORD(CountBits);
Ring[2] := INT_TO_WORD(State.Next);
F_OutcomeAppend := State.Total;
END_FUNCTION
