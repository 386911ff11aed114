# cutbox-conformance: one device node checked against docs/device_contract.md
# over SocketCAN. The schedule (plan), the box's end of the link (box_end), the
# bus session with the node (session), the checks by contract area (analysis,
# checks_*), the text and JSON reports (report_*), main.
cutbox_tool(cutbox-conformance
            cutbox_conformance.cc
            plan.cc
            box_end.cc
            session.cc
            analysis.cc
            checks_frames.cc
            checks_answers.cc
            checks_probes.cc
            checks_watchdog.cc
            checks_cycle.cc
            checks_auth.cc
            report_text.cc
            report_json.cc)
target_link_libraries(cutbox-conformance PRIVATE cutbox_bus_tools)
