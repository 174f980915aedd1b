(* FB_TestWords: register decoding (high word first) and clamping of the timing registers. *)
FUNCTION_BLOCK FB_TestWords
VAR
    Ok : BOOL;
END_VAR
IF TEST('UdintFromTwoWords') THEN
    Ok := AssertEquals_UDINT(Expected := UDINT#16#12345678, Actual := F_WordsToUdint(High := 16#1234, Low := 16#5678), Message := 'high word first');
    Ok := AssertEquals_UDINT(Expected := UDINT#4294967295, Actual := F_WordsToUdint(High := 16#FFFF, Low := 16#FFFF), Message := 'max UDINT');
    Ok := TEST_FINISHED();
END_IF;
IF TEST('LintFromFourWords') THEN
    Ok := AssertEquals_LINT(Expected := LINT#16#0001000200030004, Actual := F_WordsToLint(W3 := 1, W2 := 2, W1 := 3, W0 := 4), Message := 'highest word first');
    Ok := AssertEquals_LINT(Expected := LINT#-1, Actual := F_WordsToLint(W3 := 16#FFFF, W2 := 16#FFFF, W1 := 16#FFFF, W0 := 16#FFFF), Message := 'twos complement');
    Ok := AssertEquals_LINT(Expected := LINT#5000000000, Actual := F_WordsToLint(W3 := 0, W2 := 1, W1 := 16#2A05, W0 := 16#F200), Message := '5e9 us');
    Ok := TEST_FINISHED();
END_IF;
IF TEST('ClampMsToUs') THEN
    Ok := AssertEquals_LINT(Expected := LINT#40000, Actual := F_ClampMsToUs(RawMs := 0, DefaultMs := 40, MinMs := 5, MaxMs := 150), Message := '0 means default');
    Ok := AssertEquals_LINT(Expected := LINT#150000, Actual := F_ClampMsToUs(RawMs := 1000, DefaultMs := 40, MinMs := 5, MaxMs := 150), Message := 'clamped to max');
    Ok := AssertEquals_LINT(Expected := LINT#5000, Actual := F_ClampMsToUs(RawMs := 2, DefaultMs := 40, MinMs := 5, MaxMs := 150), Message := 'clamped to min');
    Ok := AssertEquals_LINT(Expected := LINT#150000, Actual := F_ClampMsToUs(RawMs := 16#FFFF, DefaultMs := 40, MinMs := 5, MaxMs := 150), Message := '65535 is large, not negative');
    Ok := AssertEquals_LINT(Expected := LINT#77000, Actual := F_ClampMsToUs(RawMs := 77, DefaultMs := 40, MinMs := 5, MaxMs := 150), Message := 'in range kept');
    Ok := TEST_FINISHED();
END_IF;
IF TEST('RegisterCodes') THEN
    Ok := AssertEquals_WORD(Expected := 0, Actual := F_ModeCode(Value := MODE_SAFE), Message := 'SAFE');
    Ok := AssertEquals_WORD(Expected := 1, Actual := F_ModeCode(Value := MODE_AUTO), Message := 'AUTO');
    Ok := AssertEquals_WORD(Expected := 2, Actual := F_ModeCode(Value := MODE_MANUAL), Message := 'MANUAL');
    Ok := AssertEquals_WORD(Expected := 1, Actual := F_TargetResultCode(Value := TR_ACCEPTED), Message := 'ACCEPTED');
    Ok := AssertEquals_WORD(Expected := 4, Actual := F_TargetResultCode(Value := TR_DUPLICATE), Message := 'DUPLICATE');
    Ok := AssertEquals_WORD(Expected := 8, Actual := F_TargetResultCode(Value := TR_BUSY), Message := 'BUSY');
    Ok := AssertEquals_WORD(Expected := 9, Actual := F_TargetResultCode(Value := TR_NOT_AUTO), Message := 'NOT_AUTO');
    Ok := AssertEquals_WORD(Expected := 3, Actual := F_FaultCode(Value := FLT_HEARTBEAT), Message := 'HEARTBEAT');
    Ok := AssertEquals_WORD(Expected := 6, Actual := F_FaultCode(Value := FLT_SENSOR_TIMEOUT), Message := 'SENSOR_TIMEOUT');
    Ok := AssertEquals_WORD(Expected := 8, Actual := F_ManualResultCode(Value := MR_ABORTED), Message := 'ABORTED');
    Ok := AssertEquals_WORD(Expected := 0, Actual := F_TargetOutcomeCode(Value := OC_NONE), Message := 'outcome NONE');
    Ok := AssertEquals_WORD(Expected := 1, Actual := F_TargetOutcomeCode(Value := OC_FIRED), Message := 'FIRED');
    Ok := AssertEquals_WORD(Expected := 2, Actual := F_TargetOutcomeCode(Value := OC_MISSED), Message := 'MISSED');
    Ok := AssertEquals_WORD(Expected := 3, Actual := F_TargetOutcomeCode(Value := OC_CLEARED), Message := 'CLEARED');
    Ok := TEST_FINISHED();
END_IF;
END_FUNCTION_BLOCK
