"""The export targets' names and help, importable without the exporters (for the CLI parser)."""

TARGET_NAMES = ["openplc", "plcopen-xml", "codesys", "twincat"]
TARGET_HELP = (
    "openplc: one .st file for OpenPLC v3; plcopen-xml: PLCopen TC6 XML (Beremiz, OpenPLC "
    "Editor); codesys / twincat: PLCopen TC6 XML with that platform's adapter"
)
