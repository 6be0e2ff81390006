# A state machine of a behaviour changed state.
builtin_interfaces/Time stamp
string machine
string source
string target
string event
