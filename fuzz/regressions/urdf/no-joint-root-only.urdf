<robot name="x">~<link name="a"/>0link namez="b"/>int>eeeeeeeeeeeeeeeeeeeeeeeeeeeee</robot>
