description: >
  Every partner hidden behind buildings. On the sample (a synthetic rig) "hidden" is the ground
  truth of scene.json (rendered depth and segmentation): car 5 only.
turns:
  - user: Stitch the surround view from the sample street
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: background_stitching}]}}
      - {tool: stitch_surround_view, args: {rig: street}}
  - user: load the sample partners
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: relative_pose}]}}
      - {tool: load_partners_file, args: {file: street-partners}}
  - user: let me see every partner hidden behind buildings
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: view_change, partner_id: "5"}, {agent: foreground_rendering, partner_id: "5"}]}
      - {tool: compute_view, args: {partner_id: "5"}}
      - {tool: set_render_style, args: {partner_id: "5", see_through: true}}
    expect:
      executed: [compute_view, set_render_style, render_partners]
      partners:
        "5": {see_through: true, hidden: true, view: not_null}
        "1": {see_through: false, hidden: false, view: null}
      reply: [car 5]
