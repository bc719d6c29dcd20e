# PN532 (HSU) conformance, the suite plays the host: cases for an empty field (option
# tag: false; skipped otherwise). Literal bytes: docs/pn532.md, the research notes.
cases:
  - name: in_list_passive_target_none
    doc: with MxRtyPassiveActivation 1 (RFConfiguration 05 FF 01 01) InListPassiveTarget answers 0 targets (D5 4B 00)
    steps:
      - send: "00 00 FF 06 FA D4 32 05 FF 01 01 F4 00"
        expect: "00 00 FF 00 FF 00  00 00 FF 02 FE D5 33 F8 00"
        frames: 2
      - send: "{frame(D4 4A 01 00)}"
        expect: "00 00 FF 00 FF 00  00 00 FF 03 FD D5 4B 00 E0 00"
        frames: 2
        within: 1.0
