/* The model file and the rig, linked into the firmware image. DTRT_MODEL_PATH and
   DTRT_RIG_PATH are given by the Makefile (-D...). The model sits in its own read-only
   section, 64-byte aligned, as parse_model_file requires. */
    .section .rodata.dtrt_model, "a"
    .balign 64
    .global dtrt_model_begin
dtrt_model_begin:
    .incbin DTRT_MODEL_PATH
    .global dtrt_model_end
dtrt_model_end:
    .section .rodata.dtrt_rig, "a"
    .global dtrt_rig_begin
dtrt_rig_begin:
    .incbin DTRT_RIG_PATH
    .global dtrt_rig_end
dtrt_rig_end:
    .section .note.GNU-stack, "", %progbits
