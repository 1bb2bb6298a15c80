import json
print(json.dumps({"error": "the JSBSim anchor script is not written yet"}))
