(* T_OutcomeRing: the outcome ring as the gateway reads it (OutcomeRing), one block of words:
   OutcomeHeaderWords (3) header words, then OutcomeRingSize (15) entries of OutcomeEntryWords (8)
   words (bound = 3 + 15 * 8 - 1; plc/tests/test_params.py checks it). Layout: F_OutcomeAppend.
   A named array type: MatIEC matches array types by name (a VAR_EXTERNAL or VAR_IN_OUT of an
   anonymous ARRAY does not match the global or argument it names). *)
TYPE
    T_OutcomeRing : ARRAY[0..122] OF WORD;
END_TYPE
