# PN532 (HSU) conformance, the suite plays the host: cases that need no tag in the field.
# Sends may use {frame(TFI DATA)} (a whole normal information frame) and {dcs} (the DCS of
# the frame so far); expectations are the literal bytes of docs/pn532.md and the
# research traces, with ?? for bytes that vary between chips and {dcs} checked on what came.
# Every command is answered by the ACK 00 00 FF 00 FF 00 and then its response: those
# replies hold two frames (frames: 2). docs/conformance_pn532.md lists the sources.
cases:
  - name: wake_up
    doc: HSU wake-up bytes (55 55 and zeros, libnfc's) get no reply; SAMConfiguration then gets the ACK and D5 15
    steps:
      - send: "55 55 00 00 00 00 00 00 00 00 00 00 00 00 00 00"
        expect: silence
        within: 0.1
      - send: "00 00 FF 05 FB D4 14 01 14 01 02 00"
        expect: "00 00 FF 00 FF 00  00 00 FF 02 FE D5 15 16 00"
        frames: 2

  - name: get_firmware_version
    doc: GetFirmwareVersion is answered with IC 0x32 (a PN532) and three version bytes
    send: "{frame(D4 02)}"
    expect: "00 00 FF 00 FF 00  00 00 FF 06 FA D5 03 32 ?? ?? ?? {dcs} 00"
    frames: 2

  - name: sam_configuration
    doc: SAMConfiguration normal mode without timeout or IRQ (nfcpy's form) gets the bare D5 15
    send: "{frame(D4 14 01 00 00)}"
    expect: "00 00 FF 00 FF 00  00 00 FF 02 FE D5 15 16 00"
    frames: 2

  - name: nack_repeats_the_response
    doc: a host NACK makes the chip send its last response again, without an ACK
    steps:
      - send: "{frame(D4 02)}"
        expect: "00 00 FF 00 FF 00  00 00 FF 06 FA D5 03 32 ?? ?? ?? {dcs} 00"
        frames: 2
      - send: "00 00 FF FF 00 00"
        expect: "00 00 FF 06 FA D5 03 32 ?? ?? ?? {dcs} 00"

  - name: syntax_error_frame
    doc: a well-framed command with bad parameters (InListPassiveTarget MaxTg 3) gets the ACK, then the error frame
    send: "{frame(D4 4A 03 00)}"
    expect: "00 00 FF 00 FF 00  00 00 FF 01 FF 7F 81 00"
    frames: 2

  - name: bad_lcs
    doc: a frame whose LCS does not match LEN gets no ACK and no reply (the host resends after 15 ms)
    send: "00 00 FF 02 FD D4 02 2A 00"
    expect: silence
    within: 0.1

  - name: bad_dcs
    doc: a frame whose DCS does not match its data gets no ACK and no reply
    send: "00 00 FF 02 FE D4 02 2B 00"
    expect: silence
    within: 0.1

  - name: wrong_tfi
    doc: frames with a TFI other than D4 (D5, the chip's own, and D3) are not commands and get nothing
    steps:
      - send: "00 00 FF 02 FE D5 02 29 00"
        expect: silence
        within: 0.1
      - send: "00 00 FF 02 FE D3 02 2B 00"
        expect: silence
        within: 0.1

  - name: truncated_frame_then_resync
    doc: a frame cut after its TFI gets nothing; the next good frame is answered
    steps:
      - send: "00 00 FF 02 FE D4"
        expect: silence
        within: 0.1
      - send: "{frame(D4 02)}"
        expect: "00 00 FF 00 FF 00  00 00 FF 06 FA D5 03 32 ?? ?? ?? {dcs} 00"
        frames: 2

  - name: resync_after_noise
    doc: line noise without a start code in front of a good frame is ignored and the frame answered
    send: "55 AA 13 FF 00 00 FE 7F 00 {frame(D4 02)}"
    expect: "00 00 FF 00 FF 00  00 00 FF 06 FA D5 03 32 ?? ?? ?? {dcs} 00"
    frames: 2
