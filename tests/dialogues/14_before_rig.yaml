description: Commands that need a panorama before any rig was stitched fail with a reason and leave the scene as it was.
turns:
  - user: "Partner car 7 is a red SUV at 39.95712, 116.31071, heading 92 degrees, 4.7 by 1.9 by 1.7 metres: mark it and box it"
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: relative_pose}, {agent: perspective}, {agent: asset_management}]}}
      - {tool: place_partner_gps, args: {partner_id: "7", lat: 39.95712, lon: 116.31071, heading_deg: 92, category: suv, colour: red}}
      - {text: "I cannot do that."}
    expect:
      error: true
      error_contains: [stitch]
      reply: [nothing was changed, stitch]
      scene_unchanged: true
      partner_ids: []
  - user: load partners from samples/street/partners.json
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: relative_pose}]}}
      - {tool: load_partners_file, args: {file: samples/street/partners.json}}
      - {text: "I cannot do that."}
    expect:
      error: true
      error_contains: [no surround view]
      scene_unchanged: true
  - user: add a white sedan 30 m ahead and 5 m to the left
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: relative_pose, partner_id: "1"}, {agent: perspective}, {agent: asset_management}]}}
      - {tool: place_partner_relative, args: {partner_id: "1", ahead_m: 30, left_m: 5}}
      - {text: "I cannot do that."}
    expect:
      error: true
      scene_unchanged: true
