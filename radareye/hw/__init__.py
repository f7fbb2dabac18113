"""Real hardware: the IWR6843 demo CLI (``cli_port``), serial-port discovery (``ports``), the DCA1000 UDP
protocol and byte-stream reassembly (``dca1000``), the data-port TLV parser (``tlv``), the live frame
sources (``live``: ``iwr6843``, ``iwr6843-tlv``), recording (``record``), the pre-flight check (``doctor``),
a pcap reader (``pcap``) and emulators of both devices (``emulators``, ``python -m radareye.hw.emulators``).

pyserial is imported only where a port is opened.
"""
