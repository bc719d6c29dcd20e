"""RDPL, the robot decision programming language (thesis chapter 4, Annex A).

``isa`` is the binary format (one definition for the compiler and the virtual machine),
``compiler`` the XPLC-style compiler and disassembler (console script ``rdplc``).
"""
