# One command applied by the control loop (to re-issue it on replay).
builtin_interfaces/Time stamp   # control time at which it was applied
uint64 tick                     # index of the tick that applied it
string source                   # api, ros, repl, behavior, web, ...
string task                     # empty for global commands
string method
string json                     # cartesio_cli.runtime.commands.Command.to_json()
string error                    # empty when it succeeded
