# PN532 (HSU) conformance, the suite plays the host: cases that need an NTAG21x in the
# field (option tag: true; skipped otherwise). Each case selects the tag itself first.
# Literal bytes: docs/pn532.md and the research traces; ?? = tag content, {dcs} and
# {crc_a} are checked on the bytes received.
cases:
  - name: in_list_passive_target
    doc: InListPassiveTarget 1 x 106 kbps type A finds one target with ATQA 00 44, SAK 00 and a 7-byte UID
    send: "{frame(D4 4A 01 00)}"
    expect: "00 00 FF 00 FF 00  00 00 FF 0F F1 D5 4B 01 01 00 44 00 07 ?? ?? ?? ?? ?? ?? ?? {dcs} 00"
    frames: 2
    within: 1.0

  - name: read_in_data_exchange
    doc: InDataExchange READ page 3 returns status 00 and 16 bytes (pages 3..6) starting with the NDEF CC E1 10; the chip strips the CRC
    steps:
      - send: "{frame(D4 4A 01 00)}"
        expect: "00 00 FF 00 FF 00  00 00 FF 0F F1 D5 4B 01 01 00 44 00 07 ?? ?? ?? ?? ?? ?? ?? {dcs} 00"
        frames: 2
        within: 1.0
      - send: "{frame(D4 40 01 30 03)}"
        expect: "00 00 FF 00 FF 00  00 00 FF 13 ED D5 41 00 E1 10 ?? ?? ?? ?? ?? ?? ?? ?? ?? ?? ?? ?? ?? ?? {dcs} 00"
        frames: 2

  - name: get_version_in_data_exchange
    doc: the tag's GET_VERSION (60) through InDataExchange gives 00 04 04 02 01 00 <size> 03 (NTAG21x)
    steps:
      - send: "{frame(D4 4A 01 00)}"
        expect: "00 00 FF 00 FF 00  00 00 FF 0F F1 D5 4B 01 01 00 44 00 07 ?? ?? ?? ?? ?? ?? ?? {dcs} 00"
        frames: 2
        within: 1.0
      - send: "{frame(D4 40 01 60)}"
        expect: "00 00 FF 00 FF 00  00 00 FF 0B F5 D5 41 00 00 04 04 02 01 00 ?? 03 {dcs} 00"
        frames: 2

  - name: read_in_communicate_thru
    doc: with CIU_RxMode's RxCRCEn set (80) the chip checks and strips the tag's CRC_A of an InCommunicateThru READ
    steps:
      - send: "{frame(D4 4A 01 00)}"
        expect: "00 00 FF 00 FF 00  00 00 FF 0F F1 D5 4B 01 01 00 44 00 07 ?? ?? ?? ?? ?? ?? ?? {dcs} 00"
        frames: 2
        within: 1.0
      - send: "{frame(D4 08 63 03 80)}"
        expect: "00 00 FF 00 FF 00  00 00 FF 02 FE D5 09 22 00"
        frames: 2
      - send: "00 00 FF 04 FC D4 42 30 03 B7 00"
        expect: "00 00 FF 00 FF 00  00 00 FF 13 ED D5 43 00 E1 10 ?? ?? ?? ?? ?? ?? ?? ?? ?? ?? ?? ?? ?? ?? {dcs} 00"
        frames: 2

  - name: read_in_communicate_thru_raw_crc
    doc: with RxCRCEn cleared (nfcpy's set-up) an InCommunicateThru READ brings the 16 bytes and their CRC_A; RxCRCEn is set again after
    steps:
      - send: "{frame(D4 4A 01 00)}"
        expect: "00 00 FF 00 FF 00  00 00 FF 0F F1 D5 4B 01 01 00 44 00 07 ?? ?? ?? ?? ?? ?? ?? {dcs} 00"
        frames: 2
        within: 1.0
      - send: "00 00 FF 05 FB D4 08 63 03 00 BE 00"
        expect: "00 00 FF 00 FF 00  00 00 FF 02 FE D5 09 22 00"
        frames: 2
      - send: "{frame(D4 42 30 03)}"
        expect: "00 00 FF 00 FF 00  00 00 FF 15 EB D5 43 00 E1 10 ?? ?? ?? ?? ?? ?? ?? ?? ?? ?? ?? ?? ?? ?? {crc_a} {dcs} 00"
        frames: 2
      - send: "{frame(D4 08 63 03 80)}"
        expect: "00 00 FF 00 FF 00  00 00 FF 02 FE D5 09 22 00"
        frames: 2
