# MODBUS RTU host-role cases: the suite is the master, I/O modules are on the port.
#
# Every case runs once per module id (for_each: id) with that module's options (docs:
# conformance_modbus.md). Placeholders: {id}, {foreign_id}, the addresses {coil}, {di},
# {hr}, {ir}, {reg}, {bad_hr}, {system_block}, {model_code}; {crc} is the CRC-16/MODBUS
# of the bytes before it. A case whose address option is null is skipped.
# Sources: MODBUS Application Protocol V1.1b3 (AP) §6-7, MODBUS over Serial Line V1.02
# (SL) §2.4-2.5, docs/modbus.md (the emulator's maps).
cases:
  - name: read_coils
    doc: FC 01 of one coil is answered with one data byte (AP §6.1)
    for_each: id
    send: "{id} 01 {coil:04X} 00 01 {crc}"
    expect: "{id} 01 01 ?? {crc}"
    within: "{reply_timeout}"

  - name: read_discrete_inputs
    doc: FC 02 of one discrete input is answered with one data byte (AP §6.2)
    for_each: id
    send: "{id} 02 {di:04X} 00 01 {crc}"
    expect: "{id} 02 01 ?? {crc}"
    within: "{reply_timeout}"

  - name: read_holding_registers
    doc: FC 03 of one holding register is answered with two data bytes (AP §6.3)
    for_each: id
    send: "{id} 03 {hr:04X} 00 01 {crc}"
    expect: "{id} 03 02 ?? ?? {crc}"
    within: "{reply_timeout}"

  - name: read_input_registers
    doc: FC 04 of one input register is answered with two data bytes (AP §6.4)
    for_each: id
    send: "{id} 04 {ir:04X} 00 01 {crc}"
    expect: "{id} 04 02 ?? ?? {crc}"
    within: "{reply_timeout}"

  - name: identity_registers
    doc: >-
      FC 03 of the ICP DAS system block (40481-40485) gives firmware 0100, 0000, the
      model number, 0000 and the module's address (docs/modbus.md, Register maps)
    for_each: id
    send: "{id} 03 {system_block:04X} 00 05 {crc}"
    expect: "{id} 03 0A 01 00 00 00 {model_code:04X} 00 00 00 {id} {crc}"
    within: "{reply_timeout}"

  - name: write_single_coil
    doc: FC 05 FF00 and 0000 are echoed, and FC 01 reads the coil back on, then off (AP §6.5)
    for_each: id
    steps:
      - send: "{id} 05 {coil:04X} FF 00 {crc}"
        expect: "{id} 05 {coil:04X} FF 00 {crc}"
        within: "{reply_timeout}"
      - send: "{id} 01 {coil:04X} 00 01 {crc}"
        expect: "{id} 01 01 01 {crc}"
        within: "{reply_timeout}"
      - send: "{id} 05 {coil:04X} 00 00 {crc}"
        expect: "{id} 05 {coil:04X} 00 00 {crc}"
        within: "{reply_timeout}"
      - send: "{id} 01 {coil:04X} 00 01 {crc}"
        expect: "{id} 01 01 00 {crc}"
        within: "{reply_timeout}"

  - name: write_single_register
    doc: FC 06 is echoed and FC 03 reads the value back (AP §6.6)
    for_each: id
    steps:
      - send: "{id} 06 {reg:04X} 12 34 {crc}"
        expect: "{id} 06 {reg:04X} 12 34 {crc}"
        within: "{reply_timeout}"
      - send: "{id} 03 {reg:04X} 00 01 {crc}"
        expect: "{id} 03 02 12 34 {crc}"
        within: "{reply_timeout}"

  - name: write_multiple_coils
    doc: >-
      FC 0F of two coils (on, off) is answered with address and quantity, and FC 01 reads
      them back (AP §6.11)
    for_each: id
    steps:
      - send: "{id} 0F {coil:04X} 00 02 01 01 {crc}"
        expect: "{id} 0F {coil:04X} 00 02 {crc}"
        within: "{reply_timeout}"
      - send: "{id} 01 {coil:04X} 00 02 {crc}"
        expect: "{id} 01 01 01 {crc}"
        within: "{reply_timeout}"
      - send: "{id} 0F {coil:04X} 00 02 01 00 {crc}"
        expect: "{id} 0F {coil:04X} 00 02 {crc}"
        within: "{reply_timeout}"

  - name: write_multiple_registers
    doc: FC 10 of one register is answered with address and quantity; FC 03 reads it back (AP §6.12)
    for_each: id
    steps:
      - send: "{id} 10 {reg:04X} 00 01 02 AB CD {crc}"
        expect: "{id} 10 {reg:04X} 00 01 {crc}"
        within: "{reply_timeout}"
      - send: "{id} 03 {reg:04X} 00 01 {crc}"
        expect: "{id} 03 02 AB CD {crc}"
        within: "{reply_timeout}"

  - name: exception_illegal_function
    doc: FC 09 (no public function) is refused with exception 01 (AP §7, SL §2.4.2)
    for_each: id
    send: "{id} 09 00 00 00 00 {crc}"
    expect: "{id} 89 01 {crc}"
    within: "{reply_timeout}"

  - name: exception_illegal_data_address
    doc: FC 03 of a register outside the map is refused with exception 02 (AP §7)
    for_each: id
    send: "{id} 03 {bad_hr:04X} 00 01 {crc}"
    expect: "{id} 83 02 {crc}"
    within: "{reply_timeout}"

  - name: exception_illegal_data_value
    doc: FC 03 of 126 registers (the limit is 125) is refused with exception 03 (AP §6.3, §7)
    for_each: id
    send: "{id} 03 {hr:04X} 00 7E {crc}"
    expect: "{id} 83 03 {crc}"
    within: "{reply_timeout}"

  - name: bad_crc_is_ignored
    doc: >-
      a request with a wrong CRC gets no reply, and the next good request is answered
      (SL §2.5.1.2: a frame with a CRC error is discarded)
    for_each: id
    steps:
      - send: "{id} 03 {hr:04X} 00 01 00 00"
        expect: silence
        within: "{silence_wait}"
      - send: "{id} 03 {hr:04X} 00 01 {crc}"
        expect: "{id} 03 02 ?? ?? {crc}"
        within: "{reply_timeout}"

  - name: foreign_id_is_ignored
    doc: a request to an id no module has gets no reply (SL §2.2, one server answers)
    send: "{foreign_id} 03 {hr:04X} 00 01 {crc}"
    expect: silence
    within: "{silence_wait}"

  - name: truncated_frame_is_ignored
    doc: >-
      the first four bytes of a request, then silence: no reply; the next good request is
      answered (SL §2.5.1.1: an incomplete frame is discarded)
    for_each: id
    steps:
      - send: "{id} 03 {hr:04X}"
        expect: silence
        within: "{silence_wait}"
      - send: "{id} 03 {hr:04X} 00 01 {crc}"
        expect: "{id} 03 02 ?? ?? {crc}"
        within: "{reply_timeout}"

  - name: broadcast_write
    doc: >-
      FC 05 to id 0 gets no reply and is applied: FC 01 reads the coil back on, then off
      after a broadcast 0000 (SL §2.1: broadcast requests are not answered)
    for_each: id
    steps:
      - send: "00 05 {coil:04X} FF 00 {crc}"
        expect: silence
        within: "{silence_wait}"
      - send: "{id} 01 {coil:04X} 00 01 {crc}"
        expect: "{id} 01 01 01 {crc}"
        within: "{reply_timeout}"
      - send: "00 05 {coil:04X} 00 00 {crc}"
        expect: silence
        within: "{silence_wait}"
      - send: "{id} 01 {coil:04X} 00 01 {crc}"
        expect: "{id} 01 01 00 {crc}"
        within: "{reply_timeout}"
