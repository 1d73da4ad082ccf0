<robot name="x"><link name="a"/><link name="b"/><joint name="j" type="fixed"><parent link="b"/><child link="b"/></joint></robot>
